"""Pictures of the hold test: a filmstrip of the hand and the target over time (matplotlib, no display).

Drawn from MuJoCo's geom poses of :func:`tric.core.physics.simulate` with ``record=True``: the hand's
collision boxes, the target and the obstacles as wireframes, in a fixed view around the
target's start position, one panel per chosen time.
"""

from __future__ import annotations

import numpy as np

_BOX_EDGES = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6), (5, 7), (6, 7)]


def _box_lines(pos, R, half):
    c = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    w = c @ R.T + pos
    return [w[[a, b]] for a, b in _BOX_EDGES]


def _circle(pos, R, r, z=0.0, axis=2, n=40):
    t = np.linspace(0, 2 * np.pi, n)
    pts = np.zeros((n, 3))
    i, j = [k for k in range(3) if k != axis]
    pts[:, i], pts[:, j], pts[:, axis] = r * np.cos(t), r * np.sin(t), z
    return pts @ R.T + pos


def _geom_lines(model, g, pos, R):
    import mujoco

    t, size = model.geom_type[g], model.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return _box_lines(pos, R, size)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return [_circle(pos, R, size[0], axis=a) for a in range(3)]
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        out = [_circle(pos, R, r, z) for z in (-h, h)]
        for a in np.linspace(0, 2 * np.pi, 6, endpoint=False):
            p = np.array([[r * np.cos(a), r * np.sin(a), -h], [r * np.cos(a), r * np.sin(a), h]])
            out.append(p @ R.T + pos)
        return out
    return []


def filmstrip(results, titles, times=(0.0, 0.5, 1.0, 1.5, 2.5, 4.0), half_width: float = 0.18):
    """A figure: one row per hold test, one panel per time.

    Parameters
    ----------
    results : list of tric.core.physics.HoldResult (recorded)
    titles : list of str
    times : panel times (s)

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(3.0 * len(times), 3.3 * len(results)))
    for row, (res, title) in enumerate(zip(results, titles)):
        model, ids = res.model, res.ids
        tgt = ids["target_geom"]
        centre = res.frames[0][0][tgt]
        for col, t in enumerate(times):
            k = int(np.clip(np.searchsorted(res.t, t - 1e-9), 0, len(res.t) - 1))
            xpos, xmat = res.frames[k]
            ax = fig.add_axes([col / len(times), 1 - (row + 1) / len(results), 1 / len(times),
                               0.86 / len(results)], projection="3d")
            groups = ((ids["hand_geoms"], "0.25"), (ids["obstacle_geoms"], "tab:red"), ([tgt], "tab:blue"))
            for geoms, color in groups:
                for g in geoms:
                    for ln in _geom_lines(model, int(g), xpos[g], xmat[g].reshape(3, 3)):
                        ax.plot(ln[:, 0], ln[:, 1], ln[:, 2], color=color, lw=0.8)
            for a, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
                set_lim(centre[a] - half_width, centre[a] + half_width)
            ax.set_box_aspect((1, 1, 1))
            ax.view_init(elev=20, azim=-60)
            ax.set_xticks([]), ax.set_yticks([]), ax.set_zticks([])
            ax.set_title(f"t = {res.t[k]:.1f} s, drift {1000 * res.drift_t[k]:.0f} mm", fontsize=8)
        fig.text(0.01, 1 - row / len(results) - 0.02, title, fontsize=11, fontweight="bold", va="top")
    return fig


def held_and_dropped(out_dir, seed: int = 0, tensorboard=None):
    """The teacher's grasp of ``validation_00`` (held) and the same grasp with the hand's joints
    spoiled by 0.15 rad of Gaussian noise (the first draw from ``seed`` on that drops), as
    ``physics_hold_filmstrip.png`` in ``out_dir`` (and as the image ``physics/hold_filmstrip`` in
    the TensorBoard folder ``tensorboard``, if given). Returns the path."""
    from pathlib import Path

    import torch

    from tric.core.control import ControllerConfig
    from tric.runs.evaluation import run_method
    from tric.core.physics import hold_test
    from tric.core.robot import Robot
    from tric.core.scenes import load_scene_set
    from tric.methods.teacher.controller import TeacherMethod
    from tric.core.world import World

    robot = Robot.load()
    world = World(robot)
    ro, sb = run_method(TeacherMethod(robot), load_scene_set("validation")[:1], world, ControllerConfig())
    q = robot.clamp(ro.q[:, -1])
    held = hold_test(robot, q, sb, record=True)[0]
    hand = robot.hand_mask(q.dtype)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(50):
        qs = robot.clamp(q + 0.15 * torch.randn(q.shape, generator=gen, dtype=q.dtype) * hand)
        dropped = hold_test(robot, qs, sb, record=True)[0]
        if dropped.drift > 0.1:  # falls, not merely shifts
            break
    fig = filmstrip([held, dropped], [f"teacher, {sb.names[0]}: holds (drift {1000 * held.drift:.0f} mm)",
                                      f"hand joints + 0.15 rad noise: drops"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "physics_hold_filmstrip.png"
    fig.savefig(path, dpi=90)
    if tensorboard is not None:
        from tric.runs.tblog import RunLogger

        log = RunLogger(tensorboard)
        log.figure("physics/hold_filmstrip", fig)
        log.close()
    return path


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="filmstrip of a held and a dropped grasp")
    ap.add_argument("out", nargs="?", default="results")
    ap.add_argument("--tensorboard", default=None, help="also log the figure to this TensorBoard folder")
    a = ap.parse_args()
    print(held_and_dropped(a.out, tensorboard=a.tensorboard))
