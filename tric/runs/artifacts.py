"""What the viewer and TensorBoard need of an evaluation: ``rollout.npz`` and the per-cycle curves."""

from __future__ import annotations

from pathlib import Path


def write_rollout(method, results, ro, sb, world, scenes, out: Path, logger) -> None:
    """Write ``<out>/rollout.npz`` and log the per-cycle curves.

    ``rollout.npz`` (:func:`tric.viz.viewer.load_run` reads it): ``q`` (B, T+1, 14) float32 every
    control cycle of every scene, ``names`` (B,), ``scenes`` (the scenes in the scene-file
    format), ``grasp_error`` and ``success`` (B,), ``joint_names`` and the curves of
    :func:`tric.runs.tblog.rollout_curves` (``curve_f``, ``curve_target_distance``,
    ``curve_clearance``, (B, T+1)).
    """
    import io

    import numpy as np
    import yaml

    from tric.core.fileio import atomic_write
    from tric.runs.tblog import rollout_curves

    curves = rollout_curves(method, ro, sb, world)
    rows = {r["name"]: r for r in results["scenes"]}
    arrays = {"q": ro.q.detach().cpu().numpy().astype(np.float32), "names": np.array(list(sb.names)),
              "scenes": np.array(yaml.safe_dump({"scenes": [s.to_dict() for s in scenes]}, sort_keys=False)),
              "grasp_error": np.array([rows[n]["grasp_error"] for n in sb.names]),
              "success": np.array([bool(rows[n]["success"]) for n in sb.names]),
              "joint_names": np.array(list(world.robot.joint_names)), "method": np.array(method.name),
              **{f"curve_{k}": v.astype(np.float32) for k, v in curves.items()}}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write(out / "rollout.npz", lambda tmp: Path(tmp).write_bytes(buf.getvalue()))
    logger.log_rollout_curves(curves, list(sb.names))
