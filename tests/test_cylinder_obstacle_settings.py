"""The settings added for the cylinder and obstacle experiments (issue 11).

``features.joints`` (the 14 joint angles appended to Eq. (18); Jacobian against finite
differences), ``data.fingers_only`` / ``data.fingers_steps`` (fingers-only noisy samples at the
end of each demonstration), ``data.holdout`` (a split of the training scenes),
``loss.reduction`` (Eq. (11) mean or sum, against an independent per-step sum) and the data seed
tied to ``seed``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tric.runs.dataset import DataConfig, DemoSet, draw_noisy_samples, hand_joints
from tric.core.features import TaskFeatures

CONF = Path(__file__).resolve().parents[1] / "conf"


def _compose(overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


def _q(robot, B, seed=0):
    g = torch.Generator().manual_seed(seed)
    lo, hi = robot.lower.double(), robot.upper.double()
    return lo + (hi - lo) * torch.rand(B, robot.dof, generator=g, dtype=torch.float64)


def _obj():
    T = torch.eye(4, dtype=torch.float64)
    c, s = torch.cos(torch.tensor(0.7)), torch.sin(torch.tensor(0.7))
    T[:3, :3] = torch.tensor([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=torch.float64)
    T[:3, 3] = torch.tensor([0.55, 0.05, 0.3])
    return T


# ------------------------------------------------------------------------------------ features.joints
def test_joint_features_are_q_after_the_pair_features(robot):
    tf, tfj = TaskFeatures(robot), TaskFeatures(robot, joints=True)
    assert tfj.dim == tf.dim + robot.dof == 238
    assert tfj.names[:224] == tf.names and tfj.names[224:] == [f"q:{j}" for j in robot.joint_names]
    assert TaskFeatures.has_joints(tfj.names) and not TaskFeatures.has_joints(tf.names)
    q = _q(robot, 5)
    y, yj = tf(q, _obj()), tfj(q, _obj())
    assert torch.equal(yj[:, :224], y) and torch.equal(yj[:, 224:], q)
    assert torch.allclose(tfj.features_batched(q, _obj()), yj, atol=1e-12)


def test_joint_features_jacobian_matches_finite_differences(robot):
    tfj = TaskFeatures(robot, joints=True)
    q = _q(robot, 3, seed=1)
    y, J = tfj.features_and_jacobian(q, _obj())
    assert J.shape == (3, 238, 14)
    assert torch.allclose(y, tfj(q, _obj()), atol=1e-12)
    h = 1e-6
    fd = torch.stack([(tfj(q + h * e, _obj()) - tfj(q - h * e, _obj())) / (2 * h)
                      for e in torch.eye(14, dtype=torch.float64)], dim=-1)
    assert torch.allclose(J, fd, atol=1e-6, rtol=1e-5)
    assert torch.equal(J[:, 224:], torch.eye(14, dtype=torch.float64).expand(3, 14, 14))


def test_demoset_with_joints_matches_the_joint_feature_map(robot):
    tfj = TaskFeatures(robot, joints=True)
    tf = TaskFeatures(robot)
    N, T1, M = 2, 3, 4
    q = _q(robot, N * T1, seed=2).reshape(N, T1, 14)
    qn = _q(robot, N * (T1 - 1) * M, seed=3).reshape(N, T1 - 1, M, 14)
    y, J = tf.features_and_jacobian(q.reshape(-1, 14), _obj())
    ds = DemoSet(q, torch.full((N,), T1 - 1), y.reshape(N, T1, -1), J.reshape(N, T1, 224, 14), qn,
                 tf(qn.reshape(-1, 14), _obj()).reshape(N, T1 - 1, M, -1), torch.ones(N, T1 - 1, M),
                 [{}] * N, list(tf.names))
    dj = ds.with_joints(robot.joint_names)
    dj.check()
    yj, Jj = tfj.features_and_jacobian(q.reshape(-1, 14), _obj())
    assert dj.feature_names == tfj.names
    assert torch.allclose(dj.y.reshape(-1, 238), yj) and torch.allclose(dj.J.reshape(-1, 238, 14), Jj)
    assert torch.allclose(dj.y_noise.reshape(-1, 238), tfj(qn.reshape(-1, 14), _obj()))
    assert dj.with_joints(robot.joint_names) is dj


# ------------------------------------------------------------------------------------ fingers-only noise
def test_hand_joints_are_the_sdh_joints(robot):
    hand = hand_joints(robot)
    assert hand.tolist() == [n.startswith("sdh_") for n in robot.joint_names]


def test_fingers_only_samples_move_only_the_hand_at_the_flagged_steps(robot):
    hand = hand_joints(robot)
    P, M = 6, 200
    q_prev = _q(robot, P, seed=4)
    fingers = torch.tensor([False, False, False, False, True, True])
    g = torch.Generator().manual_seed(0)
    out = draw_noisy_samples(q_prev, M, 0.07, g, lambda q, o: torch.ones(q.shape[0], dtype=torch.bool),
                             fingers=fingers, fingers_only=0.5, hand=hand)
    d = out - q_prev.unsqueeze(1)
    arm_moved = d[..., ~hand].abs().amax(-1) > 0  # (P, M)
    assert bool(arm_moved[:4].all())  # unflagged steps: Eq. (12), every joint perturbed
    frac = 1 - arm_moved[4:].double().mean()
    assert 0.4 < float(frac) < 0.6  # about half the flagged steps' samples are fingers-only
    assert bool((d[4:][~arm_moved[4:]][:, hand].abs() > 0).all())
    # with the option off the draw is Eq. (12)'s, bit for bit
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    ok = lambda q, o: torch.ones(q.shape[0], dtype=torch.bool)  # noqa: E731
    assert torch.equal(draw_noisy_samples(q_prev, 8, 0.05, g1, ok),
                       draw_noisy_samples(q_prev, 8, 0.05, g2, ok, fingers=fingers, fingers_only=0.0, hand=hand))


def test_fingers_only_redraws_stay_fingers_only(robot):
    hand = hand_joints(robot)
    q_prev = _q(robot, 2, seed=6)
    calls = {"n": 0}

    def valid(q, owner):  # reject everything once
        calls["n"] += 1
        return torch.full((q.shape[0],), calls["n"] > 1)

    out = draw_noisy_samples(q_prev, 50, 0.07, torch.Generator().manual_seed(1), valid,
                             fingers=torch.tensor([True, True]), fingers_only=1.0, hand=hand)
    assert torch.equal(out[..., ~hand], q_prev[:, ~hand].unsqueeze(1).expand(2, 50, -1))


def test_data_config_refuses_bad_fingers_and_holdout():
    with pytest.raises(ValueError, match="fingers_only"):
        DataConfig.from_dict({"fingers_only": 1.5})
    with pytest.raises(ValueError, match="holdout"):
        DataConfig.from_dict({"holdout": 1})
    with pytest.raises(ValueError, match="holdout"):
        DataConfig.from_dict({"holdout": 3, "holdout_fold": 3})


def test_holdout_split_is_a_partition():
    c = DataConfig.from_dict({"holdout": 3, "holdout_fold": 1})
    train, held = c.split(range(10))
    assert held == [1, 4, 7] and sorted(train + held) == list(range(10))
    assert DataConfig().split([0, 1]) == ([0, 1], [])


# ------------------------------------------------------------------------------------ loss.reduction
def test_sum_reduction_is_the_per_step_sum_of_eq11():
    from tric.methods.tric.cost import Cost
    from tric.methods.tric.loss import Steps, loss_g, loss_n, tric_loss

    g = torch.Generator().manual_seed(0)
    S, D, M, n = 7, 5, 4, 3
    steps = Steps(torch.rand(S, D, generator=g, dtype=torch.float64), torch.randn(S, D, n, generator=g, dtype=torch.float64),
                  torch.randn(S, n, generator=g, dtype=torch.float64), torch.rand(S, M, D, generator=g, dtype=torch.float64),
                  torch.rand(S, M, generator=g, dtype=torch.float64), torch.zeros(S, dtype=torch.long),
                  torch.arange(1, S + 1))
    cost = Cost(D, 3, seed=0)
    per_step = [2.0 * float(loss_n(cost, steps.y[i:i + 1], steps.y_noise[i:i + 1], steps.eps[i:i + 1]).detach().sum())
                + 0.4 * float(loss_g(cost, steps.y[i:i + 1], steps.J[i:i + 1], steps.dq[i:i + 1]).detach().sum())
                for i in range(S)]
    l1 = sum(float(p.detach().abs().sum()) for n_, p in cost.named_parameters() if n_ != "b")  # Eq. (11): W1, W2, W3
    tot_sum = tric_loss(cost, steps, 2.0, 0.4, 0.01, reduction="sum")["total"]
    tot_mean = tric_loss(cost, steps, 2.0, 0.4, 0.01, reduction="mean")["total"]
    assert float(tot_sum.detach()) == pytest.approx(sum(per_step) + 0.01 * l1, rel=1e-12)
    assert float(tot_mean.detach()) == pytest.approx(sum(per_step) / S + 0.01 * l1, rel=1e-12)


# ------------------------------------------------------------------------------------ config plumbing
def test_defaults_and_seed_tie_compose():
    cfg = _compose([])
    assert cfg.loss.reduction == "mean" and cfg.features.joints is False
    assert cfg.data.seed == 0 and cfg.data.fingers_only == 0.0 and cfg.data.holdout == 0
    assert _compose(["seed=3"]).data.seed == 0          # the defaults keep the paper runs' samples
    assert _compose(["seed=3", "data.seed=${seed}"]).data.seed == 3   # tied to the training seed
    for e in ("cylinder", "obstacle"):  # the experiments of issue 11 tie it: their +- includes sampling variance
        assert _compose([f"experiment={e}", "seed=2"]).data.seed == 2


@pytest.mark.slow
def test_joint_features_sum_reduction_and_holdout_end_to_end(tmp_path):
    """A small real run with every new setting on: trains, scores the held-out scenes, reloads."""
    import json

    from tric.runs.checkpoint import controller_from_checkpoint
    from tric.runs.jobs import train
    from tric.core.robot import Robot

    ov = ["scene=cylinder_train", "data.N=3", "data.holdout=3", "data.holdout_fold=2", "eval.scenes=heldout",
          "data.M_build=8", "data.M=8", "train.iterations=5", "train.restarts=1", "control.steps=60",
          "control.record_every=5", f"data.cache_dir={tmp_path / 'cache'}", "logger.tensorboard=false",
          "eval.pictures=false", "features.joints=true", "loss.reduction=sum", "data.fingers_only=0.5",
          "data.fingers_steps=3", "seed=1"]
    train(_compose(ov), out_dir=tmp_path / "run", progress=False)
    res = json.loads((tmp_path / "run" / "results.json").read_text())
    assert [r["name"] for r in res["scenes"]] == ["cylinder_train_02"]
    hist = res["training"]["history"]
    assert hist["settings"]["reduction"] == "sum" and res["training"]["demonstrations"] == 2
    method, ck = controller_from_checkpoint(tmp_path / "run", Robot.load())
    assert method.features.joints and method.pre.raw_names[-14:] == [f"q:{j}" for j in Robot.load().joint_names]


# ------------------------------------------------------------------------------------ scene sets
def test_grid_obstacle_sets_put_the_box_in_front_of_the_grid_targets():
    import numpy as np

    from tric.core.scenes import grid_points, load_scene_set

    for name, size, side in (("grid_obstacle", 0.06, 0.06), ("grid_obstacle_large", 0.10, -0.11)):
        scenes = load_scene_set(name)
        assert len(scenes) == 27
        targets = np.array([s.target.position for s in scenes])
        assert np.allclose(targets, grid_points(np.array([0.35, -0.25, 0.15]), np.array([0.75, 0.25, 0.55])))
        start = np.array([0.238, 0.0, 0.709])
        for s, c in zip(scenes, targets):
            (box,) = s.obstacles
            assert np.allclose(box.to_dict()["size"], [size] * 3)
            d = start - c
            off = np.asarray(box.position) - (c + 0.45 * d)  # the side offset, horizontal and across d
            assert abs(np.linalg.norm(off) - abs(side)) < 1e-9 and abs(off @ d) < 1e-9 and abs(off[2]) < 1e-12


def test_cylinder_offset_moves_each_cylinder_5_to_10_cm_horizontally():
    import numpy as np

    from tric.core.scenes import load_scene_set

    scenes = load_scene_set("cylinder_shifted")
    p = np.array([s.target.position for s in scenes]) - np.array([0.55, 0.0, 0.30])
    r = np.linalg.norm(p[:, :2], axis=1)
    assert len(scenes) == 10 and (r >= 0.05 - 1e-12).all() and (r <= 0.10 + 1e-12).all() and np.allclose(p[:, 2], 0)
    assert len({round(float(a), 6) for a in np.arctan2(p[:, 1], p[:, 0])}) == 10
