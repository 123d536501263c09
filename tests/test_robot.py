"""Correctness of the robot model (tric/core/robot.py) and of the bundled URDF.

Forward kinematics is checked against yourdfpy (independent parser and NumPy FK, mimic joints
included) and, for the coupled knuckle, against poses written out by hand from the URDF numbers.
Broken URDFs are generated from the bundled text with lxml edits and must each be refused with
a :class:`tric.core.errors.RobotModelError` naming the file and the problem.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from lxml import etree

from tric.core.errors import RobotModelError
from tric.core.description import default_description
from tric.core.robot import Robot

LANDMARK_FRAMES = default_description().landmarks

POS_TOL64 = 1e-9  # m, the brief's bound on float64 FK
ROT_TOL64 = 1e-9  # rad
TIGHT64 = 1e-12  # what float64 FK must actually reach (float32 rounding is ~1e-7)
TOL32 = 1e-5  # float32 FK vs the float64 reference


# ---------------------------------------------------------------------------------- helpers
def rot_err(R, R_ref):
    """Geodesic angle between rotations, accurate for small angles: (...,) ndarray."""
    d = np.swapaxes(R_ref, -1, -2) @ R
    skew = d - np.swapaxes(d, -1, -2)
    s = 0.5 * np.linalg.norm(np.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], -1), axis=-1)
    c = 0.5 * (np.trace(d, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)


def rpy_matrix(r, p, y):
    """URDF rpy (fixed-axis X, then Y, then Z): Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def homogeneous(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def origin_of(el):
    """4x4 pose of an ``<origin>`` child of ``el`` (identity when absent)."""
    o = el.find("origin")
    if o is None:
        return np.eye(4)
    xyz = [float(v) for v in o.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in o.get("rpy", "0 0 0").split()]
    return homogeneous(rpy_matrix(*rpy), xyz)


def edit_urdf(text, fn):
    """Apply ``fn(root)`` to the parsed URDF and return the new XML text."""
    root = etree.fromstring(text.encode())
    fn(root)
    return etree.tostring(root, encoding="unicode")


def joint_el(root, name):
    (el,) = root.xpath(f"/robot/joint[@name='{name}']")
    return el


def link_el(root, name):
    (el,) = root.xpath(f"/robot/link[@name='{name}']")
    return el


def remove(el):
    el.getparent().remove(el)


# ---------------------------------------------------------------------------------- the URDF file
def test_urdf_validates_and_parses_strictly(urdf_path, yourdfpy_model):
    assert yourdfpy_model.validate(), yourdfpy_model.errors
    parser = etree.XMLParser(recover=False, remove_blank_text=True)
    root = etree.parse(str(urdf_path), parser).getroot()
    assert root.tag == "robot"
    links = [el.get("name") for el in root.findall("link")]
    joints = root.findall("joint")
    assert len(set(links)) == len(links)
    assert len({j.get("name") for j in joints}) == len(joints)
    # a tree: every link but one root is the child of exactly one joint
    children = [j.find("child").get("link") for j in joints]
    parents = {j.find("parent").get("link") for j in joints}
    assert len(set(children)) == len(children)
    assert set(children) | parents <= set(links)
    assert set(links) - set(children) == {"world"}
    for j in joints:
        if j.get("type") != "fixed":
            assert j.find("axis") is not None, j.get("name")
            lim = j.find("limit")
            assert float(lim.get("lower")) < float(lim.get("upper")), j.get("name")


def test_urdf_dof_and_landmarks(robot, yourdfpy_model):
    assert robot.dof == 14
    assert robot.joint_names == list(yourdfpy_model.actuated_joint_names)
    assert robot.joint_names[:7] == [f"arm_{i}_joint" for i in range(1, 8)]
    assert "sdh_finger_21_joint" not in robot.joint_names  # the mimic joint is not actuated
    mim = yourdfpy_model.joint_map["sdh_finger_21_joint"].mimic
    assert mim.joint == "sdh_knuckle_joint"
    assert set(LANDMARK_FRAMES) == {"tip_1", "tip_2", "tip_3", "digit_1", "digit_2", "digit_3", "palm_center"}
    for f in LANDMARK_FRAMES:
        assert f in yourdfpy_model.link_map and f in robot.frame_to_idx
    assert set(robot.frame_to_idx) == set(yourdfpy_model.link_map)


def test_limits_match_urdf(robot, yourdfpy_model):
    for i, name in enumerate(robot.joint_names):
        lim = yourdfpy_model.joint_map[name].limit
        assert robot.lower[i].item() == lim.lower and robot.upper[i].item() == lim.upper
    assert robot.lower.dtype == robot.upper.dtype == torch.float64


def test_parent_links_and_coupling(robot, urdf_text):
    root = etree.fromstring(urdf_text.encode())
    expected = {j.find("child").get("link"): j.find("parent").get("link") for j in root.findall("joint")}
    assert robot.parent_link == expected
    E = robot.coupling()
    assert E.shape == (len(robot.chain_joint_names), 14)
    for r, name in enumerate(robot.chain_joint_names):
        src = "sdh_knuckle_joint" if name == "sdh_finger_21_joint" else name
        expected_row = torch.zeros(14, dtype=torch.float64)
        expected_row[robot.joint_names.index(src)] = 1.0
        assert torch.equal(E[r], expected_row), name


def test_collision_primitives_match_urdf(robot, urdf_text):
    root = etree.fromstring(urdf_text.encode())
    expected = []
    for link in root.findall("link"):
        for col in link.findall("collision"):
            g = col.find("geometry")
            if g.find("sphere") is not None:
                shape, size = "sphere", (float(g.find("sphere").get("radius")),)
            elif g.find("box") is not None:
                shape, size = "box", tuple(float(v) for v in g.find("box").get("size").split())
            else:
                c = g.find("cylinder")
                shape, size = "cylinder", (float(c.get("radius")), float(c.get("length")))
            expected.append((link.get("name"), shape, size, origin_of(col)))
    got = robot.collision_primitives
    assert len(got) == len(expected) > 0
    for prim, (link, shape, size, origin) in zip(got, expected):
        assert (prim.link, prim.shape, prim.size) == (link, shape, size)
        np.testing.assert_allclose(prim.origin, origin, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------- forward kinematics
def test_fk_float64_matches_yourdfpy_every_link(robot, ref_fk):
    q, frames, T_ref = ref_fk["q"], ref_fk["frames"], ref_fk["T"]
    assert q.shape == (100, 14) and "sdh_finger_21_link" in frames
    assert bool(robot.within_limits(q).all())
    T = robot.link_poses(q, frames).numpy()  # (B, F, 4, 4)
    assert T.dtype == np.float64
    pos = np.linalg.norm(T[..., :3, 3] - T_ref[..., :3, 3], axis=-1)
    rot = rot_err(T[..., :3, :3], T_ref[..., :3, :3])
    worst = frames[int(np.argmax(pos.max(0)))]
    assert pos.max() <= POS_TOL64, f"position error {pos.max():.3g} m at {worst}"
    assert rot.max() <= ROT_TOL64, f"rotation error {rot.max():.3g} rad"
    np.testing.assert_array_equal(T[..., 3, :], np.broadcast_to([0.0, 0.0, 0.0, 1.0], T[..., 3, :].shape))
    # float64 really is float64 end to end (offsets rebuilt from the URDF numbers)
    assert pos.max() < TIGHT64 and np.abs(T - T_ref).max() < TIGHT64


def test_fk_forward_kinematics_layout(robot, ref_fk):
    q, frames, T_ref = ref_fk["q"][:10], ref_fk["frames"], ref_fk["T"][:10]
    T = robot.forward_kinematics(q)
    assert T.shape == (len(robot.frame_to_idx), 10, 4, 4)
    for i, f in enumerate(frames):
        np.testing.assert_allclose(T[robot.frame_to_idx[f]].numpy(), T_ref[:, i], rtol=0, atol=TIGHT64)


def test_fk_float32(robot, ref_fk):
    q, frames, T_ref = ref_fk["q"], ref_fk["frames"], ref_fk["T"]
    T32 = robot.link_poses(q.float(), frames)
    assert T32.dtype == torch.float32
    err32 = np.abs(T32.double().numpy() - T_ref).max()
    err64 = np.abs(robot.link_poses(q, frames).numpy() - T_ref).max()
    assert err32 <= TOL32
    # float32 rounding is visible (so the two paths differ), float64 is orders of magnitude below it
    assert err32 > 1e-9
    assert err64 < 1e-4 * err32


def test_coupled_knuckle_against_hand_written_poses(robot):
    """finger_11 turns by +q_k about its z, finger_21 (mimic, axis -z) by -q_k: written out from the URDF."""
    qk = torch.linspace(0.0, np.pi / 2, 7, dtype=torch.float64)
    q = torch.zeros(7, 14, dtype=torch.float64)
    q[:, robot.joint_names.index("sdh_knuckle_joint")] = qk
    T = robot.link_poses(q, ["sdh_palm_link", "sdh_finger_11_link", "sdh_finger_21_link"]).numpy()
    rel11 = np.linalg.inv(T[:, 0]) @ T[:, 1]
    rel21 = np.linalg.inv(T[:, 0]) @ T[:, 2]
    for b, a in enumerate(qk.tolist()):
        e11 = homogeneous(rpy_matrix(0, 0, np.pi) @ rpy_matrix(0, 0, a), (0.01905, 0.033, 0.0745))
        e21 = homogeneous(rpy_matrix(0, 0, np.pi) @ rpy_matrix(0, 0, -a), (0.01905, -0.033, 0.0745))
        np.testing.assert_allclose(rel11[b], e11, rtol=0, atol=1e-12)
        np.testing.assert_allclose(rel21[b], e21, rtol=0, atol=1e-12)


def test_zero_pose_geometry(robot):
    """q = 0: arm upright, flange 0.25 + 0.408 + 0.3165 + 0.1927 m above the base, on the z axis."""
    T = robot.link_poses(torch.zeros(14, dtype=torch.float64), ["world", "arm_1_link", "arm_7_link"])[0].numpy()
    np.testing.assert_allclose(T[0], np.eye(4), atol=1e-15)
    np.testing.assert_allclose(T[2, :3, 3], [0.0, 0.0, 1.1672], rtol=0, atol=1e-12)
    z, _ = robot.joint_axes_world(robot.forward_kinematics(torch.zeros(1, 14, dtype=torch.float64)))
    assert abs(abs(z[robot.chain_joint_names.index("arm_1_joint"), 0, 2].item()) - 1.0) < 1e-12


def test_mimic_multiplier_and_offset(urdf_text, tmp_path, random_q, yourdfpy_poses):
    """A general mimic (multiplier -0.5, offset 0.1) is applied as yourdfpy applies it."""
    import yourdfpy

    def fn(root):
        m = joint_el(root, "sdh_finger_21_joint").find("mimic")
        m.set("multiplier", "-0.5")
        m.set("offset", "0.1")

    path = tmp_path / "mimic.urdf"
    path.write_text(edit_urdf(urdf_text, fn))
    rob = Robot.load(path)
    E, c = rob._E, rob._c
    r = rob.chain_joint_names.index("sdh_finger_21_joint")
    assert E[r, rob.joint_names.index("sdh_knuckle_joint")].item() == -0.5 and c[r].item() == 0.1
    q = random_q(rob, 10, 7)
    frames = ["sdh_finger_21_link", "digit_2", "tip_2"]
    ref = yourdfpy_poses(yourdfpy.URDF.load(str(path), load_meshes=False), rob.joint_names, q.numpy(), frames)
    np.testing.assert_allclose(rob.link_poses(q, frames).numpy(), ref, rtol=0, atol=TIGHT64)


def test_mimic_multiplier_zero(urdf_text, tmp_path, random_q, yourdfpy_poses):
    import yourdfpy

    def fn(root):
        joint_el(root, "sdh_finger_21_joint").find("mimic").set("multiplier", "0")

    path = tmp_path / "mimic0.urdf"
    path.write_text(edit_urdf(urdf_text, fn))
    rob = Robot.load(path)
    q = random_q(rob, 3, 8)
    ref = yourdfpy_poses(yourdfpy.URDF.load(str(path), load_meshes=False), rob.joint_names, q.numpy(), ["tip_2"])
    np.testing.assert_allclose(rob.link_poses(q, ["tip_2"]).numpy(), ref, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------------- input checks
@pytest.mark.parametrize("dtype", [torch.int32, torch.int64, torch.bool])
def test_integer_q_refused(robot, dtype):
    with pytest.raises(TypeError, match="floating-point"):
        robot.forward_kinematics(torch.zeros(2, 14, dtype=dtype))


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_q_refused(robot, dtype):
    with pytest.raises(TypeError, match="float32 and float64"):
        robot.link_poses(torch.zeros(2, 14, dtype=dtype), ["tip_1"])


def test_non_tensor_q_refused(robot):
    with pytest.raises(TypeError, match="torch.Tensor"):
        robot.forward_kinematics(np.zeros((2, 14)))


@pytest.mark.parametrize("shape", [(13,), (2, 13), (2, 15), (2, 3, 14), (14, 1)])
def test_wrong_shape_refused(robot, shape):
    with pytest.raises(ValueError, match=r"\(B, 14\)"):
        robot.forward_kinematics(torch.zeros(shape, dtype=torch.float64))


def test_scalar_q_refused(robot):
    with pytest.raises(ValueError):
        robot.forward_kinematics(torch.tensor(0.0, dtype=torch.float64))


def test_single_configuration_accepted(robot, ref_fk):
    q = ref_fk["q"][3]
    assert q.shape == (14,)
    single = robot.link_poses(q, ["tip_1", "palm_center"])
    batch = robot.link_poses(q.unsqueeze(0), ["tip_1", "palm_center"])
    assert single.shape == (1, 2, 4, 4)
    assert torch.equal(single, batch)
    assert robot.forward_kinematics(q).shape == (len(robot.frame_to_idx), 1, 4, 4)


def test_unknown_frame_refused(robot):
    with pytest.raises(KeyError, match="no_such_frame"):
        robot.link_poses(torch.zeros(14, dtype=torch.float64), ["tip_1", "no_such_frame"])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_fk_cuda_matches_cpu(robot, ref_fk):
    q = ref_fk["q"]
    for dtype, tol in ((torch.float64, 1e-12), (torch.float32, TOL32)):
        T = robot.link_poses(q.to("cuda", dtype), ref_fk["frames"])
        assert T.device.type == "cuda" and T.dtype == dtype
        assert np.abs(T.double().cpu().numpy() - ref_fk["T"]).max() <= tol


# ---------------------------------------------------------------------------------- loading
def test_load_valid_copy(robot, urdf_path, tmp_path, ref_fk):
    path = tmp_path / "copy" / "lwa3_sdh.urdf"
    path.parent.mkdir()
    shutil.copy(urdf_path, path)
    rob = Robot.load(path)
    assert rob.path == path
    assert rob.joint_names == robot.joint_names
    assert rob.fingerprint == robot.fingerprint
    q = ref_fk["q"][:5]
    assert torch.equal(rob.forward_kinematics(q), robot.forward_kinematics(q))
    rob_str = Robot.load(str(path))
    assert rob_str.path == path


def _set(joint, attr, value):
    def fn(root):
        joint_el(root, joint).set(attr, value)
    return fn


def _remove_link(name):
    return lambda root: remove(link_el(root, name))


def _remove_landmark(root):
    remove(link_el(root, "palm_center"))
    remove(joint_el(root, "palm_center_joint"))


def _remove_child(joint, tag):
    return lambda root: remove(joint_el(root, joint).find(tag))


def _set_child(joint, tag, attr, value):
    def fn(root):
        joint_el(root, joint).find(tag).set(attr, value)
    return fn


def _duplicate_link(root):
    root.append(etree.fromstring('<link name="tip_1"/>'))


def _second_root(root):
    root.append(etree.fromstring('<link name="stray_a"/>'))
    root.append(etree.fromstring('<link name="stray_b"/>'))
    root.append(etree.fromstring(
        '<joint name="stray" type="fixed"><parent link="stray_a"/><child link="stray_b"/></joint>'))


BAD_EDITS = {
    "missing_child_link": (_remove_link("tip_1"), ["tip_1_joint", "missing child link 'tip_1'"]),
    "unknown_joint_type": (_set("sdh_finger_12_joint", "type", "rotary"),
                           ["sdh_finger_12_joint", "unknown type 'rotary'"]),
    "missing_landmark": (_remove_landmark, ["missing landmark frame", "palm_center"]),
    "wrong_dof": (_set("sdh_finger_13_joint", "type", "fixed"), ["13 actuated", "expected 14"]),
    "missing_axis": (_remove_child("arm_3_joint", "axis"), ["arm_3_joint", "no <axis>"]),
    "mimic_unknown_joint": (_set_child("sdh_finger_21_joint", "mimic", "joint", "sdh_knuckle"),
                            ["sdh_finger_21_joint", "mimics unknown joint 'sdh_knuckle'"]),
    "mimic_fixed_joint": (_set_child("sdh_finger_21_joint", "mimic", "joint", "sdh_palm_joint"),
                          ["sdh_finger_21_joint", "not an actuated joint"]),
    "missing_limit": (_remove_child("sdh_thumb_2_joint", "limit"), ["sdh_thumb_2_joint", "no <limit"]),
    "inverted_limits": (_set_child("arm_2_joint", "limit", "lower", "2.5"), ["lower > upper", "arm_2_joint"]),
    "duplicate_link": (_duplicate_link, ["duplicate link names", "tip_1"]),
    "second_root": (_second_root, ["root link"]),
}


def _check_error(excinfo, path, needles):
    err = excinfo.value
    assert err.path == str(path)
    msg = str(err)
    assert msg.startswith(str(path) + ": ")
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"


@pytest.mark.parametrize("case", sorted(BAD_EDITS))
def test_bad_urdf_refused(case, urdf_text, tmp_path):
    fn, needles = BAD_EDITS[case]
    bad = edit_urdf(urdf_text, fn)
    assert bad != urdf_text
    path = tmp_path / f"{case}.urdf"
    path.write_text(bad)
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(path)
    _check_error(excinfo, path, needles)


def test_malformed_xml_refused(urdf_text, tmp_path):
    path = tmp_path / "truncated.urdf"
    path.write_text(urdf_text[: len(urdf_text) // 2])
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(path)
    _check_error(excinfo, path, ["malformed XML"])


def test_wrong_root_refused(tmp_path):
    path = tmp_path / "notarobot.urdf"
    path.write_text('<?xml version="1.0"?><sdf><link name="a"/></sdf>')
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(path)
    _check_error(excinfo, path, ["root element is <sdf>"])


@pytest.mark.parametrize("kind", ["missing", "directory"])
def test_unreadable_file_refused(kind, tmp_path):
    path = tmp_path / "nope.urdf"
    if kind == "directory":
        path.mkdir()
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(path)
    _check_error(excinfo, path, ["cannot read"])


def test_custom_landmark_missing(urdf_path):
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(urdf_path, landmarks=("tip_1", "tip_4"))
    _check_error(excinfo, urdf_path, ["missing landmark frame", "tip_4"])
    assert "tip_1'" not in str(excinfo.value)


def test_robot_model_error_is_value_error():
    assert issubclass(RobotModelError, ValueError)


# ---------------------------------------------------------------------------------- known loader bugs
def test_encoding_declaration_accepted(urdf_text, tmp_path):
    path = tmp_path / "encoded.urdf"
    path.write_text(urdf_text.replace('<?xml version="1.0"?>', '<?xml version="1.0" encoding="UTF-8"?>', 1))
    assert Robot.load(path).dof == 14


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_zero_axis_refused(urdf_text, tmp_path):
    path = tmp_path / "zero_axis.urdf"
    path.write_text(edit_urdf(urdf_text, lambda root: joint_el(root, "arm_3_joint").find("axis").set("xyz", "0 0 0")))
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(path)
    _check_error(excinfo, path, ["arm_3_joint", "axis"])


def test_non_utf8_file_refused(urdf_text, tmp_path):
    path = tmp_path / "latin1.urdf"
    path.write_bytes(urdf_text.encode().replace(b"Schunk LWA 3 arm", b"Schunk \xe9 arm", 1))
    with pytest.raises(RobotModelError) as excinfo:
        Robot.load(path)
    _check_error(excinfo, path, ["UTF-8"])


def test_forward_kinematics_is_not_memoised(robot, fk_counter):
    """Every call computes (state is passed, not cached): an in-place change of ``q`` is seen."""
    q = torch.zeros(2, robot.dof, dtype=torch.float64)
    T1 = robot.forward_kinematics(q)
    T1b = robot.forward_kinematics(q)
    assert len(fk_counter) == 2 and T1b is not T1
    q[0, 0] = 0.7
    T2 = robot.forward_kinematics(q)
    torch.testing.assert_close(T2, robot.forward_kinematics(q.clone()), rtol=0, atol=0)
    assert not torch.equal(T2[:, 0], T1[:, 0])


def test_kinematics_rows_equal_a_fresh_computation(robot, fk_counter):
    """:class:`tric.core.kinematics.Kinematics`: rows of a batch's result (what the rollout hands
    from the merit's candidates to the safety check) equal the kinematics computed for those rows
    alone, bit for bit, and ``replace_rows`` puts another result's rows in place."""
    g = torch.Generator().manual_seed(4)
    trial = robot.clamp(torch.randn(24, robot.dof, generator=g, dtype=torch.float64))
    kin = robot.kinematics(trial)
    assert len(fk_counter) == 1
    index = torch.tensor([5, 9, 23])
    rows = kin.rows(index)
    fresh = robot.kinematics(trial[index])
    for a, b in ((rows.q, fresh.q), (rows.T, fresh.T), (rows.z, fresh.z), (rows.o, fresh.o)):
        assert torch.equal(a, b)
    given = robot.kinematics(trial[index], kin.T.index_select(1, index))  # FK given: only the axes computed
    assert len(fk_counter) == 2 and torch.equal(given.z, fresh.z)
    other = robot.kinematics(robot.clamp(trial[index] + 0.1))
    merged = kin.replace_rows(index, other)
    assert torch.equal(merged.T[:, index], other.T) and torch.equal(merged.q[index], other.q)
    keep = torch.tensor([i for i in range(24) if i not in (5, 9, 23)])
    assert torch.equal(merged.z[:, keep], kin.z[:, keep])
    assert torch.equal(kin.q, trial)  # kin itself is unchanged
    with pytest.raises(ValueError, match="lack"):
        kin.replace_rows(index, robot.kinematics(trial[index], axes=False))


def test_joint_axes_follow_the_fk_result(robot):
    """The joint axes from an FK result: moving every frame of configuration 0 moves its origins."""
    q = torch.zeros(2, robot.dof, dtype=torch.float64)
    T = robot.forward_kinematics(q).clone()
    z, o = robot.joint_axes_world(T)
    T2 = T.clone()
    T2[:, 0, :3, 3] += 1.0  # moves every origin of configuration 0
    z2, o2 = robot.joint_axes_world(T2)
    torch.testing.assert_close(o2[:, 0], o[:, 0] + 1.0, rtol=0, atol=1e-15)
    torch.testing.assert_close(z2, z, rtol=0, atol=0)


def test_level_fk_equals_the_library_fk(robot, random_q):
    """The cycle's FK (:class:`tric.core.kinematics.LevelFK`, behind ``Robot.kinematics``) gives
    pytorch-kinematics' poses for every frame bit for bit, in float64 and float32, for batches of 1, 8 (one scene's
    merit candidates), either side of its switch to the batch-last layout (``BATCH_LAST_MIN``), 120 (15 scenes'
    candidates) and 16,384 (a validity chunk of the data set's noisy samples), for the bundled robot and the Panda
    (whose fingers are prismatic): the noisy samples' collision check (``RobotCollisionModel.clear``) takes its FK
    from it, and the data sets and rollouts must not move. Both layouts give the same bits, signs of zeros
    included. Under autograd ``Robot.kinematics`` takes the library's FK (LevelFK writes in place)."""
    from tric.core.kinematics import BATCH_LAST_MIN, LevelFK
    from tric.core.robot import Robot

    for rob in (robot, Robot.load(description="panda")):
        for dtype in (torch.float64, torch.float32):
            fk = LevelFK(rob, dtype)
            for n in (1, 8, BATCH_LAST_MIN - 1, BATCH_LAST_MIN, 120, 16384):
                q = random_q(rob, n, 17 + n).to(dtype)
                ref = rob.forward_kinematics(q)
                assert torch.equal(fk(q), ref), (rob.description.name, dtype, n)
                kin = rob.kinematics(q, axes=False)
                assert torch.equal(kin.T, ref)
                # the batch-last poses where that layout ran: T's rows [R | p], batch last, signs of zeros too
                assert (kin.poses is None) == (n < BATCH_LAST_MIN)
                if kin.poses is not None:
                    top = ref[:, :, :3].permute(0, 2, 3, 1)
                    assert torch.equal(kin.poses, top) and torch.equal(torch.signbit(kin.poses), torch.signbit(top))
                    rows = torch.tensor([n - 1, 0, 3])
                    assert torch.equal(kin.rows(rows).poses, top.index_select(3, rows))
                if n <= 120:  # the other layout on the same batch
                    other = fk._batch_first(q) if n >= BATCH_LAST_MIN else fk._batch_last(q)
                    assert torch.equal(other, ref) and torch.equal(torch.signbit(other), torch.signbit(fk(q)))
    q = random_q(robot, 3, 5).requires_grad_(True)
    kin = robot.kinematics(q)
    kin.T[:, :, :3, 3].sum().backward()
    assert q.grad is not None and bool(torch.isfinite(q.grad).all())


def test_jacobian_products_give_einsums_numbers():
    """``row_times_jacobian`` and ``matrix_times_jacobian`` (the teacher's task Jacobians) compute
    what the einsums they replace computed, to the last bit (the control cycle's rollouts must not
    move; the frame Jacobians themselves are checked against finite differences in test_teacher.py)."""
    from tric.core.robot import matrix_times_jacobian, row_times_jacobian

    g = torch.Generator().manual_seed(3)
    for dtype in (torch.float64, torch.float32):
        for B in (1, 8, 120):
            a = torch.randn(B, 3, 3, generator=g, dtype=torch.float64).to(dtype)
            J = torch.randn(B, 3, 3, 14, generator=g, dtype=torch.float64).to(dtype)
            assert torch.equal(row_times_jacobian(a, J), torch.einsum("bkc,bkcn->bkn", a, J))
            assert torch.equal(row_times_jacobian(a[:, 0], J[:, 0]), torch.einsum("bc,bcn->bn", a[:, 0], J[:, 0]))
            M = torch.randn(B, 7, 3, 3, generator=g, dtype=torch.float64).to(dtype)
            Jv = torch.randn(B, 7, 3, 14, generator=g, dtype=torch.float64).to(dtype)
            assert torch.equal(matrix_times_jacobian(M, Jv), torch.einsum("bkcd,bkdn->bkcn", M, Jv))



def test_actuated_columns_give_the_couplings_product(robot):
    """``chain_to_actuated`` by the coupling's column picks (:class:`tric.core.robot.ActuatedColumns`, taken from
    ``PICKS_MIN_ROWS`` rows; tested here at every batch) gives the
    (... x nj) @ (nj x n) product's numbers bit for bit, zeros' signs included, for both robots (the Panda's fingers
    and the hand's knuckles are mimic pairs), on values with exact and negative zeros as the Jacobians' masks make
    them; a coupling with another multiplier, or a column with three ones or none, is not taken for picks."""
    from tric.core.robot import ActuatedColumns, Robot, _picks, chain_to_actuated

    g = torch.Generator().manual_seed(4)
    for rob in (robot, Robot.load(description="panda")):
        cols = rob.actuated_columns()
        assert cols is not None and len(cols.second) == 1, rob.description.name
        for dtype in (torch.float64, torch.float32):
            E = rob.coupling(dtype)
            for shape in ((1, 8), (15, 56), (120,)):
                v = torch.randn(*shape, E.shape[0], 3, generator=g, dtype=torch.float64).to(dtype)
                v[..., ::3, :] = 0.0
                v[..., 1::4, 1] = -0.0
                ref = chain_to_actuated(v, E)
                for out in (chain_to_actuated(v, E, cols), _picks(v, cols)):  # the picks at any batch
                    assert torch.equal(out, ref) and torch.equal(torch.signbit(out), torch.signbit(ref)), (shape, dtype)
                w = v[..., :1, :].expand_as(v)  # an expanded operand, as frame_jacobians passes w
                assert torch.equal(_picks(w, cols), chain_to_actuated(w, E))
    E = robot.coupling()
    assert ActuatedColumns.of(E * 0.5) is None
    E3 = E.clone()
    E3[0, 7] = 1.0  # a third chain joint on the mimic column
    assert ActuatedColumns.of(E3) is None
    assert ActuatedColumns.of(E[:, :-1].clone().index_fill_(1, torch.tensor([0]), 0.0)) is None  # an empty column


def test_masked_picks_give_the_collision_jacobians_products(robot, monkeypatch):
    """``masked_to_actuated`` (the collision Jacobian's ``(Jc * mask) @ E``) by the coupling's runs of picked
    columns (from ``MASKED_PICKS_MIN_ROWS`` rows; both paths tested here at every batch) gives the two products'
    numbers bit for bit, zeros' signs included, for both robots, with masks of -1, 0 and 1 as the pairs' joint
    masks are, and with other mask values; the runs cover every actuated column once."""
    import tric.core.robot as R

    g = torch.Generator().manual_seed(5)
    as_called = R.MASKED_PICKS_MIN_ROWS
    for rob in (robot, R.Robot.load(description="panda")):
        cols = rob.actuated_columns()
        covered = [j + i for j, _, n in cols.runs for i in range(n)]
        assert covered == list(range(len(cols.first))), cols.runs
        assert all(int(cols.first[j + i]) == k + i for j, k, n in cols.runs for i in range(n))
        for dtype in (torch.float64, torch.float32):
            E = rob.coupling(dtype)
            for B, P in ((1, 20), (1, 185), (15, 185)):
                v = torch.randn(B, P, E.shape[0], generator=g, dtype=torch.float64).to(dtype)
                v[:, ::3] = 0.0
                v[:, 1::4, 1::2] = -0.0
                for mask in (torch.randint(-1, 2, (P, E.shape[0]), generator=g).to(dtype),
                             torch.randn(P, E.shape[0], generator=g, dtype=torch.float64).to(dtype)):
                    ref = torch.mm((v * mask).view(B * P, -1), E).view(B, P, -1)
                    for MIN in (as_called, 1):  # and the picks at every batch
                        monkeypatch.setattr(R, "MASKED_PICKS_MIN_ROWS", MIN)
                        out = R.masked_to_actuated(v, mask, E, cols)
                        assert torch.equal(out, ref) and torch.equal(torch.signbit(out), torch.signbit(ref)), (B, P)
                    assert torch.equal(R.masked_to_actuated(v, mask, E, None), ref)
