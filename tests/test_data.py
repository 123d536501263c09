"""The demonstration data set (tric.runs.dataset): noisy samples of Eq. (12), build_dataset against
features and weights recomputed independently, the cache, and users' demonstration files."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from tric.runs.dataset import (DataConfig, DemonstrationError, DemoSet, build_dataset, cache_key, cached,
                       draw_noisy_samples, load_demonstrations, save_demonstrations)

f64 = torch.float64


# ------------------------------------------------------------------------------------ noisy samples
def test_noisy_samples_without_rejection_are_eq12():
    """Everything accepted: exactly q_prev + sigma * N(0, I) from the same generator stream."""
    g = torch.Generator().manual_seed(0)
    q_prev = torch.randn(4, 14, generator=g, dtype=f64)
    out = draw_noisy_samples(q_prev, 6, 0.05, torch.Generator().manual_seed(5),
                             lambda q, owner: torch.ones(q.shape[0], dtype=torch.bool))
    ref = q_prev.unsqueeze(1) + 0.05 * torch.randn(4, 6, 14, generator=torch.Generator().manual_seed(5), dtype=f64)
    torch.testing.assert_close(out, ref, rtol=0, atol=0)


def test_noisy_samples_only_valid_and_reproducible():
    """valid_fn rejects the half-space q_0 > q_prev_0 + 0.02 of the sample's owner."""
    g = torch.Generator().manual_seed(1)
    P, M, n = 5, 40, 14
    q_prev = torch.randn(P, n, generator=g, dtype=f64)
    calls = []

    def valid(q, owner):
        calls.append(owner.clone())
        # every sample is near its owner's configuration (owner is the row of q_prev)
        assert float((q - q_prev[owner]).abs().max()) < 0.05 * 8
        return q[:, 0] <= q_prev[owner, 0] + 0.02

    a = draw_noisy_samples(q_prev, M, 0.05, torch.Generator().manual_seed(7), valid)
    assert a.shape == (P, M, n)
    assert bool((a[..., 0] <= q_prev[:, None, 0] + 0.02).all())
    assert len(calls) > 1, "the rejected region must have caused redraws"
    assert sorted(calls[0].unique().tolist()) == list(range(P))
    b = draw_noisy_samples(q_prev, M, 0.05, torch.Generator().manual_seed(7), valid)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    c = draw_noisy_samples(q_prev, M, 0.05, torch.Generator().manual_seed(8), valid)
    assert not torch.equal(a, c)
    # the other joints are untouched by the rejection: their spread is sigma (200 samples, 10 % tolerance)
    std = (a[..., 1:] - q_prev[:, None, 1:]).std()
    assert abs(float(std) - 0.05) < 0.005


def test_noisy_samples_give_up_after_max_rounds():
    q_prev = torch.zeros(2, 3, dtype=f64)
    with pytest.raises(RuntimeError, match="still invalid after 3 redraw rounds"):
        draw_noisy_samples(q_prev, 4, 0.05, torch.Generator().manual_seed(0),
                           lambda q, owner: torch.zeros(q.shape[0], dtype=torch.bool), max_rounds=3)


def test_teacher_demonstrations_unscored_are_the_scored_motions(robot):
    """A data set's build asks for the teacher's motions only (``scored=False``): bit for bit the motions of the
    scored call, without its scores (the grasp metric, the epsilon quality, the penetration of every cycle: a third of
    the scored call, 1.76 -> 1.17 s on the 27 grid scenes here, benchmarks/train_parts.py)."""
    from tric.core.control import ControllerConfig
    from tric.core.scenes import Scene, Shape
    from tric.core.world import World
    from tric.methods.teacher.controller import TeacherConfig
    from tric.runs.training_data import teacher_demonstrations

    world = World(robot)
    scenes = [Scene("a", Shape.sphere(0.05, (0.5, 0.1, 0.3))), Scene("b", Shape.sphere(0.05, (0.45, -0.1, 0.4)))]
    ctrl = ControllerConfig(steps=40, record_every=4)
    q, lengths, res = teacher_demonstrations(robot, world, scenes, TeacherConfig(), ctrl)
    q2, lengths2, res2 = teacher_demonstrations(robot, world, scenes, TeacherConfig(), ctrl, scored=False)
    assert q.shape == (2, 11, 14) and torch.equal(q, q2) and torch.equal(lengths, lengths2)
    assert [r["name"] for r in res["scenes"]] == ["a", "b"] and res2 is None


# ------------------------------------------------------------------------------------ build_dataset
@pytest.fixture(scope="module")
def tiny(robot):
    """2 demonstrations of 5 steps (the second 3 steps, then padded), M_build = 4."""
    from tric.core.scenes import Scene, Shape
    from tric.methods.teacher.controller import home_posture

    scenes = [Scene("a", Shape.sphere(0.05, (0.5, 0.1, 0.3))), Scene("b", Shape.sphere(0.05, (0.45, -0.1, 0.4)))]
    g = torch.Generator().manual_seed(3)
    step = 0.02 * torch.randn(2, 1, 14, generator=g, dtype=f64)
    q = home_posture().view(1, 1, 14) + torch.arange(6, dtype=f64).view(1, 6, 1) * step
    lengths = torch.tensor([5, 3])
    q[1, 4:] = q[1, 3]
    assert bool(robot.within_limits(q.reshape(-1, 14)).all())
    limit0 = q[1, 0, 0] + 0.01  # scene 1 only: reject samples with q_0 above this

    def valid(qq, owner):
        ok = robot.within_limits(qq)
        return ok & ((owner != 1) | (qq[:, 0] <= limit0))

    cfg = DataConfig(M=4, M_build=4, N=2, seed=11)
    ds = build_dataset(robot, scenes, q, lengths, valid, cfg, progress=False)
    return scenes, q, lengths, cfg, ds, limit0


def test_build_dataset_shapes(tiny):
    scenes, q, lengths, cfg, ds, _ = tiny
    assert ds.q.shape == (2, 6, 14) and ds.lengths.tolist() == [5, 3]
    assert ds.y.shape == (2, 6, 224) and ds.J.shape == (2, 6, 224, 14)
    assert ds.q_noise.shape == (2, 5, 4, 14) and ds.y_noise.shape == (2, 5, 4, 224) and ds.eps.shape == (2, 5, 4)
    assert len(ds.feature_names) == 224 and ds.feature_names[0] == "x:tip_1@object"
    assert ds.scenes == [s.to_dict() for s in scenes] and ds.N == 2


def test_build_dataset_features_recomputed(robot, tiny):
    from tric.core.features import TaskFeatures

    scenes, q, lengths, cfg, ds, _ = tiny
    tf = TaskFeatures(robot)
    obj = torch.stack([torch.from_numpy(s.target.pose) for s in scenes])  # (2, 4, 4)
    y = tf(q.reshape(-1, 14), obj.repeat_interleave(6, 0)).reshape(2, 6, 224)
    J = tf.jacobian(q.reshape(-1, 14), obj.repeat_interleave(6, 0)).reshape(2, 6, 224, 14)
    torch.testing.assert_close(ds.y.to(f64), y, rtol=0, atol=2e-6)
    torch.testing.assert_close(ds.J.to(f64), J, rtol=0, atol=2e-5)
    yn = tf(ds.q_noise.reshape(-1, 14), obj.repeat_interleave(5 * 4, 0)).reshape(2, 5, 4, 224)
    torch.testing.assert_close(ds.y_noise.to(f64), yn, rtol=0, atol=2e-5)


def test_build_dataset_noise_and_weights(tiny):
    from tric.methods.tric.loss import sample_weights

    scenes, q, lengths, cfg, ds, limit0 = tiny
    torch.testing.assert_close(ds.eps.to(f64), sample_weights(q, ds.q_noise, lengths), rtol=1e-6, atol=1e-7)
    # Eq. (14) by brute force: eps = min over the remaining states s = t..T_i of |q~ - q_s|; 0 on padding
    for i in range(2):
        for t in range(1, 6):
            for m in range(4):
                if t > int(lengths[i]):
                    assert float(ds.eps[i, t - 1, m]) == 0.0
                    continue
                d = min(float(torch.linalg.norm(ds.q_noise[i, t - 1, m] - q[i, s]))
                        for s in range(t, int(lengths[i]) + 1))
                assert float(ds.eps[i, t - 1, m]) == pytest.approx(d, rel=1e-6)
    # samples around q_{t-1} of their own demonstration; the scene-1 rule was applied to scene 1 only
    dev = ds.q_noise - q[:, :5].unsqueeze(2)
    assert float(dev.abs().max()) < 8 * cfg.sigma
    assert bool((ds.q_noise[1, ..., 0] <= limit0).all())
    assert bool((ds.q_noise[0, ..., 0] > limit0).any())  # scene 0's samples were not subject to the rule


def test_build_dataset_reproducible_and_seeded(robot, tiny):
    scenes, q, lengths, cfg, ds, limit0 = tiny

    def valid(qq, owner):
        return robot.within_limits(qq) & ((owner != 1) | (qq[:, 0] <= limit0))

    again = build_dataset(robot, scenes, q, lengths, valid, cfg, progress=False)
    torch.testing.assert_close(again.q_noise, ds.q_noise, rtol=0, atol=0)
    other = build_dataset(robot, scenes, q, lengths, valid, DataConfig(M=4, M_build=4, N=2, seed=12), progress=False)
    assert not torch.equal(other.q_noise, ds.q_noise)


def test_demoset_steps_and_state_dict(tiny):
    from tric.core.features import FeaturePreprocessor

    scenes, q, lengths, cfg, ds, _ = tiny
    pre = FeaturePreprocessor.fit(ds.raw_training_features(), ds.feature_names)
    st = ds.steps(pre, M=3, dtype=f64)
    assert st.S == 5 + 3 and st.M == 3 and st.D == pre.dim
    # step k of demo i at time t: y(q_t), dq = q_t - q_{t-1}
    for k in range(st.S):
        i, t = int(st.demo[k]), int(st.t[k])
        assert 1 <= t <= int(lengths[i])
        torch.testing.assert_close(st.dq[k], q[i, t] - q[i, t - 1], rtol=0, atol=1e-15)
        torch.testing.assert_close(st.y[k], pre.transform(ds.y[i, t].to(f64)), rtol=0, atol=1e-6)  # float32 storage
    back = DemoSet.from_state_dict(ds.state_dict())
    for name in DemoSet._TENSORS:
        torch.testing.assert_close(getattr(back, name), getattr(ds, name), rtol=0, atol=0)
    assert back.scenes == ds.scenes and back.feature_names == ds.feature_names
    sub = ds.subset([1])
    torch.testing.assert_close(sub.q_noise[0], ds.q_noise[1], rtol=0, atol=0)
    assert sub.scenes == [ds.scenes[1]]


# ------------------------------------------------------------------------------------ cache
def _small_demoset(seed=0):
    g = torch.Generator().manual_seed(seed)
    N, T, M, D, n = 2, 3, 2, 5, 14
    return DemoSet(torch.randn(N, T + 1, n, generator=g, dtype=f64), torch.tensor([3, 2]),
                   torch.randn(N, T + 1, D, generator=g), torch.randn(N, T + 1, D, n, generator=g),
                   torch.randn(N, T, M, n, generator=g, dtype=f64), torch.randn(N, T, M, D, generator=g),
                   torch.rand(N, T, M, generator=g), [{"name": "x"}, {"name": "y"}], [f"f{i}" for i in range(D)])


def _same(a: DemoSet, b: DemoSet):
    return all(torch.equal(getattr(a, t), getattr(b, t)) for t in DemoSet._TENSORS) and a.scenes == b.scenes


class _Builder:
    def __init__(self, seed=0):
        self.calls, self.seed = 0, seed

    def __call__(self):
        self.calls += 1
        return _small_demoset(self.seed + self.calls)


def _cache_files(d):
    return sorted(p.name for p in d.iterdir())


def test_cache_reuse_and_rebuild_on_key(tmp_path):
    build = _Builder()
    key = {"scenes": ["a", "b"], "M_build": 4}
    a = cached(key, tmp_path, build, progress=False)
    assert build.calls == 1
    files = _cache_files(tmp_path)
    assert len(files) == 1 and files[0].startswith("dataset-") and files[0].endswith(".pt")
    # the file is a plain state dict (weights_only) equal to what was built
    assert _same(DemoSet.from_state_dict(torch.load(tmp_path / files[0], weights_only=True)), a)
    b = cached(dict(key), tmp_path, build, progress=False)
    assert build.calls == 1 and _same(a, b)
    c = cached({**key, "M_build": 5}, tmp_path, build, progress=False)
    assert build.calls == 2 and not _same(a, c)
    assert len(_cache_files(tmp_path)) == 2
    assert cache_key(key) == cache_key({"M_build": 4, "scenes": ["a", "b"]})  # key order does not matter
    assert cache_key(key) != cache_key({**key, "M_build": 5})


@pytest.mark.parametrize("damage", ["garbage", "truncated", "wrong_structure", "empty"])
def test_corrupt_cache_file_is_rebuilt(tmp_path, damage):
    build = _Builder()
    key = {"k": 1}
    cached(key, tmp_path, build, progress=False)
    (path,) = tmp_path.iterdir()
    blob = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(os.urandom(len(blob)))
    elif damage == "truncated":
        path.write_bytes(blob[: len(blob) // 2])
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        torch.save({"q": torch.zeros(1)}, path)
    ds = cached(key, tmp_path, build, progress=False)
    assert build.calls == 2
    assert _same(ds, DemoSet.from_state_dict(torch.load(path, weights_only=True)))  # the good file is back


def test_inconsistent_cache_file_is_rebuilt(tmp_path):
    build = _Builder()
    key = {"k": 2}
    cached(key, tmp_path, build, progress=False)
    (path,) = tmp_path.iterdir()
    sd = torch.load(path, weights_only=True)
    sd["y_noise"] = sd["y_noise"][:, :1]  # one time step of noisy features lost
    torch.save(sd, path)
    cached(key, tmp_path, build, progress=False)
    assert build.calls == 2


def test_cache_write_is_atomic(tmp_path, monkeypatch):
    """A write that fails half way leaves neither a partial cache file nor a temporary file."""
    real_save = torch.save

    def failing_save(obj, f, *a, **kw):
        with open(f, "wb") as fh:
            fh.write(b"PK\x03\x04 partial")
        raise OSError("disk full")

    build = _Builder()
    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        cached({"k": 3}, tmp_path, build, progress=False)
    assert _cache_files(tmp_path) == []
    monkeypatch.setattr(torch, "save", real_save)
    # and a failing build writes nothing
    def bad_build():
        raise RuntimeError("teacher failed")

    with pytest.raises(RuntimeError, match="teacher failed"):
        cached({"k": 4}, tmp_path, bad_build, progress=False)
    assert _cache_files(tmp_path) == []


# ------------------------------------------------------------------------------------ demonstration files
@pytest.fixture
def demo_arrays(robot):
    from tric.core.scenes import Scene, Shape
    from tric.methods.teacher.controller import home_posture

    g = torch.Generator().manual_seed(17)
    q = home_posture().view(1, 1, 14) + 0.05 * torch.randn(2, 7, 14, generator=g, dtype=f64)
    q = robot.clamp(q.reshape(-1, 14)).reshape(2, 7, 14)
    lengths = torch.tensor([6, 4])
    scenes = [Scene("d0", Shape.sphere(0.05, (0.5, 0.0, 0.3))),
              Scene("d1", Shape.box((0.05, 0.05, 0.1), (0.55, 0.1, 0.2), (0.0, 0.0, 0.3)),
                    (Shape.box((0.1, 0.3, 0.02), (0.55, 0.1, 0.4)),))]
    return q, lengths, scenes


def test_demonstrations_round_trip(tmp_path, robot, demo_arrays):
    q, lengths, scenes = demo_arrays
    path = tmp_path / "demos.npz"
    save_demonstrations(path, q, lengths, scenes)
    assert _cache_files(tmp_path) == ["demos.npz"]  # written atomically, no temporary left
    q2, l2, s2 = load_demonstrations(path, robot)
    assert q2.dtype == f64 and l2.dtype == torch.long
    assert l2.tolist() == [6, 4] and s2 == scenes
    torch.testing.assert_close(q2[0], q[0], rtol=0, atol=0)
    torch.testing.assert_close(q2[1, :5], q[1, :5], rtol=0, atol=0)
    torch.testing.assert_close(q2[1, 5:], q[1, 4].expand(2, 14), rtol=0, atol=0)  # padded with the last state


def _write(path, **arrays):
    np.savez(path, **arrays)
    return path


def _scenes_text(scenes):
    import yaml

    return np.array(yaml.safe_dump({"scenes": [s.to_dict() for s in scenes]}, sort_keys=False))


def _expect_error(path, robot, *words, one_line=True):
    with pytest.raises(DemonstrationError) as info:
        load_demonstrations(path, robot)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert not one_line or "\n" not in msg, msg
    for w in words:
        assert w in msg, (w, msg)
    return msg


def test_demonstration_errors(tmp_path, robot, demo_arrays):
    q, lengths, scenes = demo_arrays
    qn, ln, sc = q.numpy(), lengths.numpy(), _scenes_text(scenes)
    _expect_error(_write(tmp_path / "missing.npz", q=qn, lengths=ln), robot, "missing", "scenes")
    _expect_error(_write(tmp_path / "shape.npz", q=qn[..., :13], lengths=ln, scenes=sc), robot, "q must have shape",
                  "(2, 7, 13)")
    _expect_error(_write(tmp_path / "one.npz", q=qn[:, :1], lengths=ln, scenes=sc), robot, "T >= 1")
    bad = qn.copy()
    bad[1, 2, 9] = np.nan
    _expect_error(_write(tmp_path / "nan.npz", q=bad, lengths=ln, scenes=sc), robot, "demonstration 1", "q[2]",
                  robot.joint_names[9], "not finite")
    bad = qn.copy()
    bad[0, 3, 1] = float(robot.upper[1]) + 0.2
    _expect_error(_write(tmp_path / "limits.npz", q=bad, lengths=ln, scenes=sc), robot, "demonstration 0", "q[3]",
                  robot.joint_names[1], "outside its limits")
    _expect_error(_write(tmp_path / "len0.npz", q=qn, lengths=np.array([0, 4]), scenes=sc), robot, "lengths", "[0, 4]")
    _expect_error(_write(tmp_path / "len_big.npz", q=qn, lengths=np.array([6, 7]), scenes=sc), robot, "lengths",
                  "between 1 and 6")
    _expect_error(_write(tmp_path / "len_n.npz", q=qn, lengths=np.array([6]), scenes=sc), robot, "lengths", "(2,)")
    _expect_error(_write(tmp_path / "len_f.npz", q=qn, lengths=ln.astype(float), scenes=sc), robot, "integer")
    _expect_error(_write(tmp_path / "count.npz", q=qn, lengths=ln, scenes=_scenes_text(scenes + [scenes[0].__class__(
        "d2", scenes[0].target)])), robot, "3 scenes for 2 demonstrations")
    _expect_error(_write(tmp_path / "yaml.npz", q=qn, lengths=ln, scenes=np.array("scenes: [unclosed")), robot,
                  "not valid YAML", one_line=False)  # the YAML parser's own message follows
    (tmp_path / "text.npz").write_text("not an archive")
    _expect_error(tmp_path / "text.npz", robot, "cannot read")
    _expect_error(tmp_path / "absent.npz", robot, "cannot read")


def test_nan_in_padding_is_accepted(tmp_path, robot, demo_arrays):
    """Only the valid part is checked; padding never enters training."""
    q, lengths, scenes = demo_arrays
    bad = q.numpy().copy()
    bad[1, 6, 0] = np.nan
    path = _write(tmp_path / "pad.npz", q=bad, lengths=lengths.numpy(), scenes=_scenes_text(scenes))
    q2, _, _ = load_demonstrations(path, robot)
    assert bool(torch.isfinite(q2).all())


# ------------------------------------------------------------------------------------ config
def test_data_config_refuses_unknown_keys():
    with pytest.raises(ValueError, match="Mbuild"):
        DataConfig.from_dict({"Mbuild": 3})
    with pytest.raises(ValueError, match="M_build"):
        DataConfig.from_dict({"M": 10, "M_build": 5})
    cfg = DataConfig.from_dict({"M": 5, "M_build": 5, "N": 3})
    assert (cfg.M, cfg.M_build, cfg.N) == (5, 5, 3)
    assert DataConfig.from_dict(None) == DataConfig()
