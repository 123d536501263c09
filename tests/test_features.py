"""Correctness of the Eq. (18) task features, their Jacobians and the fitted preprocessing (tric/core/features.py).

* Features against a plain NumPy re-implementation from yourdfpy poses (a loop over landmark pairs).
* Analytic Jacobians against central finite differences and against ``torch.func.jacfwd``.
* :class:`FeaturePreprocessor`: [0, 1] range, correlation pruning checked with ``np.corrcoef``,
  save/load round trip, the chain rule of ``transform_jacobian``, refusal of bad input.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tric.core.features import COORDS, FeaturePreprocessor, TaskFeatures
from tric.core.description import default_description
from tric.core.robot import Robot

LANDMARK_FRAMES = default_description().landmarks

LANDMARKS = ("object",) + LANDMARK_FRAMES
N_PAIRS = 8 * 7
FEAT_TOL = 1e-9  # features vs the NumPy reference, float64
H = 1e-6  # central-difference step (rad)
JAC_RTOL = 1e-6  # relative Jacobian error bound
JAC_FLOOR = 1e-8  # absolute floor for entries that are (near) zero; FD noise is ~1e-10


@pytest.fixture(scope="module")
def feats(robot):
    return TaskFeatures(robot)


def random_object_poses(n: int, seed: int) -> np.ndarray:
    """(n, 4, 4) poses: uniform rotations (normalised Gaussian quaternions), positions in a box."""
    rng = np.random.default_rng(seed)
    w, x, y, z = rng.standard_normal((n, 4)).T
    s = np.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / s, x / s, y / s, z / s
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = rng.uniform([0.2, -0.6, 0.0], [0.9, 0.6, 0.5], size=(n, 3))
    return T


def numpy_features(landmark_poses: np.ndarray, object_pose: np.ndarray):
    """Reference Eq. (18): ``landmark_poses`` (B, 7, 4, 4), ``object_pose`` (B, 4, 4) -> (B, 224), names.

    Written from the layout in the features module docstring: for c in (x, y, z, n), for the
    reference landmark b, for the landmark a != b: value ``R_b^T (p_a - p_b)`` or its norm.
    """
    poses = np.concatenate([object_pose[:, None], landmark_poses], axis=1)  # (B, 8, 4, 4)
    B = poses.shape[0]
    rel, names = [], []
    for b in range(8):
        for a in range(8):
            if a == b:
                continue
            Rb, pb, pa = poses[:, b, :3, :3], poses[:, b, :3, 3], poses[:, a, :3, 3]
            rel.append(np.einsum("bji,bj->bi", Rb, pa - pb))  # R_b^T (p_a - p_b)
            names.append((LANDMARKS[a], LANDMARKS[b]))
    rel = np.stack(rel, axis=1)  # (B, 56, 3)
    out = np.empty((B, 4 * N_PAIRS))
    full_names = []
    for c, coord in enumerate(COORDS):
        for k, (a, b) in enumerate(names):
            out[:, c * N_PAIRS + k] = rel[:, k, c] if c < 3 else np.sqrt((rel[:, k] ** 2).sum(-1))
            full_names.append(f"{coord}:{a}@{b}")
    return out, full_names


def fd_jacobian(fn, q: torch.Tensor, h: float = H) -> torch.Tensor:
    """Central differences of ``fn`` (B, 14) -> (B, D), batched over all 2 x 14 shifts: (B, D, 14)."""
    B, n = q.shape
    E = torch.eye(n, dtype=q.dtype) * h
    qp = (q[:, None, :] + E).reshape(B * n, n)
    qm = (q[:, None, :] - E).reshape(B * n, n)
    d = (fn(qp) - fn(qm)) / (2 * h)  # (B * n, D)
    return d.reshape(B, n, -1).transpose(1, 2)


def assert_jacobian_close(J, J_ref, rtol=JAC_RTOL, floor=JAC_FLOOR):
    err = (J - J_ref).abs()
    bound = rtol * J_ref.abs() + floor
    worst = torch.argmax((err - bound).flatten()).item()
    assert bool((err <= bound).all()), (
        f"Jacobian error {err.flatten()[worst]:.3g} vs bound {bound.flatten()[worst]:.3g} at flat index {worst}")
    rel = (J - J_ref).flatten(1).norm(dim=1) / J_ref.flatten(1).norm(dim=1)
    assert rel.max().item() <= rtol


# ---------------------------------------------------------------------------------- names
def test_names_layout(feats):
    names = feats.names
    assert feats.dim == len(names) == 224 == 8 * 7 * 4
    assert len(set(names)) == 224
    assert names[0] == "x:tip_1@object"
    assert names[N_PAIRS] == "y:tip_1@object"
    assert names[3 * N_PAIRS] == "n:tip_1@object"
    assert names[-1] == "n:digit_3@palm_center"
    assert feats.landmarks == LANDMARKS
    # every 56-block is one coordinate over the same pairs
    for c, coord in enumerate(COORDS):
        block = names[c * N_PAIRS:(c + 1) * N_PAIRS]
        assert all(n.startswith(coord + ":") for n in block)
        assert [n[2:] for n in block] == [n[2:] for n in names[:N_PAIRS]]


# ---------------------------------------------------------------------------------- values
def test_features_match_numpy_reference(robot, feats, ref_fk):
    q, frames, T_ref = ref_fk["q"], ref_fk["frames"], ref_fk["T"]
    lm = T_ref[:, [frames.index(f) for f in LANDMARK_FRAMES]]
    obj = random_object_poses(q.shape[0], seed=1)
    y_ref, names_ref = numpy_features(lm, obj)
    y = feats(q, torch.from_numpy(obj))
    assert y.shape == (100, 224) and y.dtype == torch.float64
    assert feats.names == names_ref
    err = np.abs(y.numpy() - y_ref)
    assert err.max() <= FEAT_TOL, f"max error {err.max():.3g} at {names_ref[int(err.max(0).argmax())]}"


def test_object_pose_single_and_batched(feats, ref_fk):
    q = ref_fk["q"][:6]
    obj = torch.from_numpy(random_object_poses(1, seed=2)[0])
    y_single = feats(q, obj)
    y_batched = feats(q, obj.expand(6, 4, 4).clone())
    assert y_single.shape == (6, 224)
    assert torch.equal(y_single, y_batched)
    # one configuration, shape (14,)
    y1 = feats(q[2], obj)
    assert y1.shape == (1, 224)
    torch.testing.assert_close(y1[0], y_single[2], rtol=0, atol=1e-15)
    # moving the object changes only the features that involve it
    obj2 = obj.clone()
    obj2[:3, 3] += 0.05
    changed = (feats(q, obj2) - y_single).abs().amax(0) > 1e-12
    involves_object = torch.tensor(["object" in n for n in feats.names])
    assert torch.equal(changed, involves_object)


def test_object_pose_refused(feats, ref_fk):
    q = ref_fk["q"][:2]
    with pytest.raises(ValueError, match="object_pose must have shape"):
        feats(q, torch.eye(4, dtype=torch.float64).expand(3, 4, 4))
    with pytest.raises(ValueError, match="object_pose must have shape"):
        feats(q, torch.eye(3, dtype=torch.float64))
    with pytest.raises(TypeError, match="alike"):
        feats(q, torch.eye(4, dtype=torch.float32))
    with pytest.raises(TypeError, match="torch.Tensor"):
        feats(q, np.eye(4))
    with pytest.raises(TypeError):
        feats(q.to(torch.int64), torch.eye(4, dtype=torch.float64))


def test_features_float32(feats, ref_fk):
    q = ref_fk["q"][:20]
    obj = torch.from_numpy(random_object_poses(20, seed=3))
    y64 = feats(q, obj)
    y32 = feats(q.float(), obj.float())
    assert y32.dtype == torch.float32
    assert (y32.double() - y64).abs().max().item() <= 1e-5


# ---------------------------------------------------------------------------------- Jacobians
@pytest.fixture(scope="module")
def jac_case(robot, random_q):
    q = random_q(robot, 6, seed=11)
    obj = torch.from_numpy(random_object_poses(6, seed=12))
    return q, obj


def test_jacobian_matches_finite_differences(feats, jac_case):
    q, obj = jac_case
    y, J = feats.features_and_jacobian(q, obj)
    assert y.shape == (6, 224) and J.shape == (6, 224, 14) and J.dtype == torch.float64
    torch.testing.assert_close(y, feats(q, obj), rtol=0, atol=1e-15)
    J_fd = fd_jacobian(lambda qq: feats(qq, obj.repeat_interleave(14, 0)), q)
    assert_jacobian_close(J, J_fd)
    torch.testing.assert_close(feats.jacobian(q, obj), J, rtol=0, atol=0)


def test_jacobian_matches_jacfwd(feats, jac_case):
    q, obj = jac_case[0][:2], jac_case[1][:2]
    J = feats.jacobian(q, obj)
    Jb = torch.func.jacfwd(lambda qq: feats(qq, obj))(q)  # (B, 224, B, 14)
    J_fwd = torch.diagonal(Jb, dim1=0, dim2=2).permute(2, 0, 1)
    torch.testing.assert_close(J, J_fwd, rtol=1e-12, atol=1e-12)
    # configurations do not influence each other's features
    off = Jb.clone()
    for b in range(2):
        off[b, :, b] = 0
    assert off.abs().max().item() == 0.0


def test_jacobian_structure(robot, feats, jac_case):
    """Physics the analytic Jacobian must respect, independent of any reference code."""
    q, obj = jac_case
    J = feats.jacobian(q, obj)
    hand = torch.tensor(["object" not in n for n in feats.names])
    # relative poses of hand landmarks do not depend on the arm joints
    assert J[:, hand, :7].abs().max().item() < 1e-12
    # the thumb's landmarks relative to the palm move only with the thumb joints
    thumb_palm = torch.tensor([n.endswith(("tip_3@palm_center", "digit_3@palm_center")) for n in feats.names])
    thumb_cols = [robot.joint_names.index(j) for j in ("sdh_thumb_2_joint", "sdh_thumb_3_joint")]
    other = [k for k in range(14) if k not in thumb_cols]
    assert J[:, thumb_palm][..., other].abs().max().item() < 1e-12
    assert J[:, thumb_palm][..., thumb_cols].abs().max().item() > 1e-3
    # the knuckle moves finger 2 through the mimic coupling
    k = robot.joint_names.index("sdh_knuckle_joint")
    f2 = feats.names.index("x:tip_2@palm_center")
    assert J[:, f2, k].abs().min().item() > 1e-4


def test_prismatic_joint_jacobian(urdf_text, tmp_path):
    """A prismatic joint (the last phalanx of finger 1 made to slide along its axis): the
    analytic feature Jacobian (the bracket (m_aj - m_bj) z_j) matches central differences."""
    from lxml import etree

    root = etree.fromstring(urdf_text.encode())
    (j,) = root.xpath("/robot/joint[@name='sdh_finger_13_joint']")
    j.set("type", "prismatic")
    j.find("limit").set("lower", "-0.02")
    j.find("limit").set("upper", "0.02")
    path = tmp_path / "prismatic.urdf"
    path.write_text(etree.tostring(root, encoding="unicode"))
    rob = Robot.load(path)
    assert rob.has_prismatic and sum(rob.prismatic) == 1
    feats = TaskFeatures(rob)
    g = torch.Generator().manual_seed(5)
    q = rob.clamp(0.3 * torch.randn(4, rob.dof, generator=g, dtype=torch.float64))
    obj = torch.from_numpy(random_object_poses(4, seed=6))
    y, J = feats.features_and_jacobian(q, obj)
    J_fd = fd_jacobian(lambda qq: feats(qq, obj.repeat_interleave(rob.dof, 0)), q)
    assert_jacobian_close(J, J_fd)
    k = rob.joint_names.index("sdh_finger_13_joint")
    assert J[:, :, k].abs().max() > 0.1  # the sliding joint moves the fingertip


# ---------------------------------------------------------------------------------- preprocessing
THRESH = 0.98


@pytest.fixture(scope="module")
def fit_data(robot, feats, random_q):
    q = random_q(robot, 300, seed=21)
    obj = torch.from_numpy(random_object_poses(300, seed=22))
    y = feats(q, obj)
    return y, FeaturePreprocessor.fit(y, feats.names, threshold=THRESH)


def test_preprocessor_range_on_fitting_data(fit_data, feats):
    y, pre = fit_data
    z = pre.transform(y)
    assert z.shape == (300, pre.dim) and z.dtype == torch.float64
    assert pre.names == [feats.names[i] for i in pre.keep.tolist()]
    torch.testing.assert_close(z.amin(0), torch.zeros(pre.dim, dtype=torch.float64), rtol=0, atol=1e-12)
    torch.testing.assert_close(z.amax(0), torch.ones(pre.dim, dtype=torch.float64), rtol=0, atol=1e-12)
    # leading dimensions pass through
    assert pre.transform(y[:6].reshape(2, 3, 224)).shape == (2, 3, pre.dim)


def test_preprocessor_pruning(fit_data, feats):
    y, pre = fit_data
    Y = y.numpy()
    rng = Y.max(0) - Y.min(0)
    varying = np.flatnonzero(rng > 1e-6)
    keep = pre.keep.numpy()
    assert 0 < pre.dim < len(varying) < 224  # constant features exist and pruning removed more
    assert "y:digit_1@tip_1" not in pre.names  # along the distal joint axis: constant
    assert rng[feats.names.index("y:digit_1@tip_1")] < 1e-12
    assert set(keep) <= set(varying)
    C = np.abs(np.corrcoef(Y[:, varying].T))
    pos = {int(j): i for i, j in enumerate(varying)}
    kept_rows = [pos[int(k)] for k in keep]
    Ck = C[np.ix_(kept_rows, kept_rows)]
    np.fill_diagonal(Ck, 0.0)
    assert Ck.max() <= THRESH + 1e-12
    # greedy in feature order: each dropped varying feature is too correlated with an earlier kept one
    for j in sorted(set(varying) - set(keep)):
        earlier = [pos[int(k)] for k in keep if k < j]
        assert earlier and C[pos[int(j)], earlier].max() > THRESH - 1e-12, feats.names[j]


def test_preprocessor_lower_threshold_prunes_more(fit_data, feats):
    y, pre = fit_data
    pre_low = FeaturePreprocessor.fit(y, feats.names, threshold=0.9)
    assert pre_low.dim < pre.dim


def test_preprocessor_save_load(fit_data, tmp_path):
    y, pre = fit_data
    path = tmp_path / "sub" / "features.pt"
    pre.save(path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["features.pt"]  # no temporary left behind
    sd = torch.load(path, weights_only=True)
    assert set(sd) >= {"raw_names", "lo", "scale", "keep", "threshold"}
    loaded = FeaturePreprocessor.load(path)
    assert loaded.names == pre.names and loaded.raw_names == pre.raw_names
    assert loaded.threshold == THRESH
    assert torch.equal(loaded.keep, pre.keep)
    assert torch.equal(loaded.transform(y), pre.transform(y))
    z32 = loaded.transform(y.float())
    assert z32.dtype == torch.float32
    assert (z32.double() - pre.transform(y)).abs().max().item() < 1e-4


def test_preprocessor_jacobian_matches_finite_differences(fit_data, feats, jac_case):
    _, pre = fit_data
    q, obj = jac_case
    _, J = feats.features_and_jacobian(q, obj)
    Jz = pre.transform_jacobian(J)
    assert Jz.shape == (6, pre.dim, 14)
    Jz_fd = fd_jacobian(lambda qq: pre.transform(feats(qq, obj.repeat_interleave(14, 0))), q)
    scale = pre.scale[pre.keep].view(1, -1, 1)
    assert_jacobian_close(Jz / scale, Jz_fd / scale)  # compare in metres, so the floor means the same


def test_preprocessor_refuses_bad_input(fit_data, feats):
    y, _ = fit_data
    bad = y.clone()
    bad[5, 17] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        FeaturePreprocessor.fit(bad, feats.names)
    bad[5, 17] = float("inf")
    with pytest.raises(ValueError, match="inf"):
        FeaturePreprocessor.fit(bad, feats.names)
    with pytest.raises(ValueError, match="shape"):
        FeaturePreprocessor.fit(y[:, :200], feats.names)
    with pytest.raises(ValueError, match="shape"):
        FeaturePreprocessor.fit(y[0], feats.names)
    with pytest.raises(ValueError, match="lacks"):
        FeaturePreprocessor.from_state_dict({"raw_names": feats.names, "lo": torch.zeros(224)})


def test_row_times_rotation_gives_the_small_bmms_bits():
    """The batch-last ``d^T R`` of :class:`KeptFeatures` gives what ``bmm`` of (1 x 3) by (3 x 3) gives (ATen's
    plain loop, the one :func:`tric.core.features._pair_vectors` runs), signs of zeros included: entries drawn from
    ``-0``, ``+0`` and random values, in float64 and float32."""
    from tric.core.features import _row_times_rotation

    g = torch.Generator().manual_seed(4)
    for dtype in (torch.float64, torch.float32):
        N = 4000
        pick = torch.randint(0, 3, (N, 12), generator=g)
        v = torch.where(pick == 0, -0.0, torch.where(pick == 1, 0.0, torch.randn(N, 12, generator=g, dtype=torch.float64)))
        v = v.to(dtype)
        d, R = v[:, :3], v[:, 3:].reshape(N, 3, 3)
        ref = torch.bmm(d.unsqueeze(1), R).squeeze(1)                          # (N, 3)
        out = torch.empty(3, N, dtype=dtype)
        got = _row_times_rotation(d.T.contiguous(), R.permute(1, 2, 0).contiguous(), out).T
        assert torch.equal(got, ref) and torch.equal(torch.signbit(got), torch.signbit(ref)), dtype
        # the case the + 0.0 is for: without it, all-zero terms with a -0 first would sum to -0 (bmm's loop gives +0)
        without = (d[:, :1] * R[:, 0] + d[:, 1:2] * R[:, 1]) + d[:, 2:] * R[:, 2]
        assert torch.equal(without, ref) and not torch.equal(torch.signbit(without), torch.signbit(ref))


def _kept_cases(robot, seed: int, extra=()):
    """``(robot, joints, TaskFeatures, KeptFeatures)`` for the bundled robot and the Panda, with and without the
    joint features, with random ``lo`` and ``scale`` and keep sets of some of every kind, of the norms only, of one
    pair's x and y with the last feature, and ``extra``'s (callables ``(P, D, generator) -> keep``)."""
    from tric.core.features import KeptFeatures

    g = torch.Generator().manual_seed(seed)
    for rob in (robot, Robot.load(description="panda")):
        for joints in (False, True):
            f = TaskFeatures(rob, joints=joints)
            P, D = f.n_pairs, f.dim
            keeps = [torch.randperm(D, generator=g)[:D // 2].sort().values,  # some of every kind
                     torch.arange(3 * P, 4 * P),                             # the norms only
                     torch.tensor([5, P + 5, D - 1])]                        # one pair's x and y, the last feature
            for keep in keeps + [make(P, D, g) for make in extra]:
                lo = torch.randn(D, generator=g, dtype=torch.float64)
                scale = torch.rand(D, generator=g, dtype=torch.float64) + 0.5
                yield rob, joints, f, KeptFeatures(f, FeaturePreprocessor(f.names, lo, scale, keep))


def test_kept_features_give_the_compositions_bits(robot, random_q):
    """:class:`KeptFeatures` (a learned cost's merit: the kept features from batch-last candidate poses) gives
    ``pre.transform(features(q, obj, kin))`` bit for bit, signs of zeros included: for the bundled robot and the
    Panda, float64 and float32, with and without the joint features, for keep sets of every coordinate, of norms
    only and of one pair, below ``BATCH_LAST_MIN`` (the plain composition) and above (the batch-last path), per
    configuration and shared object poses. A preprocessing fitted on other names is refused."""
    from tric.core.features import KeptFeatures
    from tric.core.kinematics import BATCH_LAST_MIN

    for rob, joints, f, kept in _kept_cases(robot, 8):
        for dtype in (torch.float64, torch.float32):
            for n in (8, BATCH_LAST_MIN, 120):
                q = random_q(rob, n, 40 + n).to(dtype)
                obj = torch.from_numpy(random_object_poses(n, n)).to(dtype)
                for o in (obj, obj[0]):
                    kin = rob.kinematics(q, axes=False)
                    assert (kin.poses is None) == (n < BATCH_LAST_MIN)
                    ref = kept.pre.transform(f(q, o, kin=kin))
                    got = kept(kin, o)
                    assert got.shape == ref.shape and got.is_contiguous()
                    assert torch.equal(got, ref), (rob.description.name, joints, kept.pre.keep.numel(), dtype, n)
                    assert torch.equal(torch.signbit(got), torch.signbit(ref))
    f = TaskFeatures(robot)
    with pytest.raises(ValueError, match="fitted on 3 features, these are 224; the first that differs is #3"):
        KeptFeatures(f, FeaturePreprocessor(f.names[:3], torch.zeros(3), torch.ones(3), torch.arange(3)))
    other = list(f.names)
    other[7] = "x:somewhere@else"
    with pytest.raises(ValueError, match=r"#7 \(x:somewhere@else against"):
        KeptFeatures(f, FeaturePreprocessor(other, torch.zeros(224), torch.ones(224), torch.arange(224)))


def test_kept_jacobian_gives_the_full_jacobians_bits(robot, random_q):
    """:meth:`KeptFeatures.with_jacobian` (the learned controller's gradient: the kept Jacobian rows only) gives
    ``pre.transform(y)`` and ``pre.transform_jacobian(J)`` of ``features_and_jacobian`` bit for bit, signs of
    zeros included: for the bundled robot and the Panda, float64 and float32, with and without the joint
    features, for keep sets of every kind, without norms, of norms only, of one norm, of one pair and of the last
    feature alone, 1 and 15 configurations, given kinematics and without; the kinematics must carry the joint axes."""
    from tric.core.features import KeptFeatures

    extra = (lambda P, D, g: torch.randperm(3 * P, generator=g)[:P].sort().values,  # no norms
             lambda P, D, g: torch.tensor([3 * P + 5]),                           # one norm
             lambda P, D, g: torch.tensor([D - 1]))                               # the last alone (a joint, with joints)
    for rob, joints, f, kept in _kept_cases(robot, 9, extra):
        for dtype in (torch.float64, torch.float32):
            for n in (1, 15):
                q = random_q(rob, n, 60 + n).to(dtype)
                q[:, ::4] = 0.0  # joints at zero: exact zeros in the levers' products
                obj = torch.from_numpy(random_object_poses(n, n)).to(dtype)
                for o in (obj, obj[0]):
                    for kin in (rob.kinematics(q), None):
                        y, J = f.features_and_jacobian(q, o, kin=kin)
                        yp, Jp = kept.with_jacobian(q, o, kin=kin)
                        ref_y, ref_J = kept.pre.transform(y), kept.pre.transform_jacobian(J)
                        assert yp.shape == ref_y.shape and Jp.shape == ref_J.shape
                        case = (rob.description.name, joints, kept.pre.keep.numel(), dtype, n)
                        assert torch.equal(yp, ref_y) and torch.equal(Jp, ref_J), case
                        assert torch.equal(torch.signbit(Jp), torch.signbit(ref_J)), case
    f = TaskFeatures(robot)
    kept = KeptFeatures(f, FeaturePreprocessor(f.names, torch.zeros(224), torch.ones(224), torch.arange(224)))
    q = random_q(robot, 2, 3)
    with pytest.raises(ValueError, match="joint axes"):
        kept.with_jacobian(q, torch.eye(4, dtype=q.dtype), kin=robot.kinematics(q, axes=False))


# ---------------------------------------------------------------------------------- large batches
def test_features_batched_equals_call(robot, random_q):
    """The chunked path (TreeFK, batch last) equals ``__call__`` up to rounding, with a per-config
    or shared pose: 1e-12 in float64, float32 rounding in float32 (other operation order)."""
    f = TaskFeatures(robot)
    q = random_q(robot, 300, seed=11)
    obj = torch.eye(4, dtype=torch.float64).repeat(300, 1, 1)
    obj[:, :3, 3] = torch.rand(300, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    ref = f(q, obj)
    got = f.features_batched(q, obj, chunk=128, compile=False)  # two full chunks and a partial one
    torch.testing.assert_close(got, ref, rtol=0, atol=1e-12)
    shared = f.features_batched(q[:70].float(), obj[0].float(), chunk=64, compile=False)
    torch.testing.assert_close(shared, f(q[:70].float(), obj[0].float()), rtol=0, atol=3e-6)
    torch.testing.assert_close(shared.double(), f(q[:70], obj[0]), rtol=0, atol=3e-6)
    fj = TaskFeatures(robot, joints=True)
    torch.testing.assert_close(fj.features_batched(q, obj, chunk=100, compile=False), fj(q, obj), rtol=0, atol=1e-12)


@pytest.mark.slow
def test_features_batched_compiled_matches_eager(robot, random_q):
    """``compile=True`` compiles (or, without a working compiler, warns and falls back): same numbers."""
    import warnings

    f = TaskFeatures(robot)
    q = random_q(robot, 200, seed=12)
    obj = torch.eye(4, dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        got = f.features_batched(q, obj, chunk=128, compile=True)
    torch.testing.assert_close(got, f(q, obj), rtol=0, atol=1e-12)
