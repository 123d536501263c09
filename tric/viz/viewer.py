"""A browser viewer of a run's evaluation rollouts: ``python -m tric.viz.viewer RUN_DIR [--port 8080]``.

Built on viser (its URDF helper builds on yourdfpy): the robot of the bundled URDF (primitive
visual geometry), the target (red), the obstacles (translucent blue), the table top, and the
three fingertips' traces over the motion (finger 1 orange, finger 2 green, thumb blue, the
colours of :mod:`tric.viz.render`). A dropdown picks the scene, a slider the control cycle (a play
button steps through it); the panel shows the scene's grasp error, success, and at the chosen
cycle the learned cost f, the fingertip distance to the target and the clearance.

It reads ``rollout.npz`` of the run directory, which ``train.py`` and ``evaluate.py`` write
after their evaluation (:func:`tric.runs.artifacts.write_rollout`): ``q`` (B, T+1, 14) every
control cycle of every scene in ``joint_names`` order, ``names``, ``scenes`` (scene-file
format), ``grasp_error``, ``success`` and the ``curve_*`` arrays (B, T+1).
"""

from __future__ import annotations

import argparse
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


class ViewerError(ValueError):
    """A run directory the viewer cannot show (names the directory and what is missing)."""


@dataclass
class RunRollouts:
    """What the viewer shows of a run (see the module docstring)."""

    q: np.ndarray            # (B, T+1, n)
    names: list
    scenes: list             # tric.core.scenes.Scene
    joint_names: list
    grasp_error: np.ndarray  # (B,)
    success: np.ndarray      # (B,) bool
    curves: dict             # name -> (B, T+1)
    method: str


def load_run(run_dir) -> RunRollouts:
    """Read ``RUN_DIR/rollout.npz``.

    Raises
    ------
    ViewerError
        When the directory or its ``rollout.npz`` is missing or unreadable.
    """
    import yaml

    from tric.core.scenes import parse_scenes

    run = Path(run_dir)
    path = run / "rollout.npz" if run.is_dir() else run
    if not path.is_file():
        raise ViewerError(f"{run}: no rollout.npz (written by train.py / evaluate.py after their evaluation; "
                          f"rerun the evaluation: python evaluate.py checkpoint={run})")
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        scenes = parse_scenes(yaml.safe_load(str(d["scenes"])), source=str(path))
        out = RunRollouts(d["q"].astype(np.float64), [str(n) for n in d["names"]], scenes,
                          [str(n) for n in d["joint_names"]], d["grasp_error"].astype(np.float64),
                          d["success"].astype(bool),
                          {k[len("curve_"):]: d[k].astype(np.float64) for k in d if k.startswith("curve_")},
                          str(d.get("method", "")))
    except (OSError, KeyError, ValueError) as exc:
        raise ViewerError(f"{path}: unreadable ({type(exc).__name__}: {exc})") from None
    B = out.q.shape[0]
    if not (len(out.names) == len(scenes) == B == len(out.grasp_error)):
        raise ViewerError(f"{path}: {B} rollouts for {len(scenes)} scenes and {len(out.names)} names")
    return out


def fingertip_traces(robot, q: np.ndarray) -> np.ndarray:
    """(B, k, T+1, 3) world positions of the k fingertips (the description's tips) over every control cycle."""
    import torch

    B, T1, n = q.shape
    tips = robot.description.tips
    p = robot.link_poses(torch.as_tensor(q, dtype=torch.float64).reshape(-1, n), tips)
    return p[..., :3, 3].reshape(B, T1, len(tips), 3).permute(0, 2, 1, 3).numpy()


def _shape_mesh(shape, color, alpha: float):
    """A trimesh of a scene shape in the world, coloured."""
    from tric.viz.render import _primitive_mesh

    m = _primitive_mesh(shape.code, _shape_size(shape))
    m.apply_transform(shape.pose)
    m.visual.face_colors = np.r_[np.asarray(color) * 255, alpha * 255].astype(np.uint8)
    return m


def _shape_size(shape) -> tuple:
    """The size row of :mod:`tric.core.scenes` (sphere: radius; box: edges; cylinder: radius, length)."""
    d = shape.to_dict()
    if d["shape"] == "sphere":
        return (float(d["radius"]), 0.0, 0.0)
    if d["shape"] == "box":
        return tuple(float(v) for v in d["size"])
    return (float(d["radius"]), float(d["length"]), 0.0)


class RolloutViewer:
    """The viser server showing one run's rollouts (see the module docstring).

    Parameters
    ----------
    run_dir : path
    host, port : the server's address (port 0: any free one; :attr:`port` says which)
    robot : tric.core.robot.Robot, optional (default: the bundled URDF)
    """

    def __init__(self, run_dir, host: str = "127.0.0.1", port: int = 8080, robot=None):
        import viser
        import yourdfpy
        from viser.extras import ViserUrdf

        from tric.core.robot import Robot, default_urdf_path
        from tric.viz.render import OBSTACLE_ALPHA, OBSTACLE_COLOR, TARGET_COLOR, landmark_color

        self.run = load_run(run_dir)
        self.robot = robot or Robot.load()
        self._colors = (TARGET_COLOR, OBSTACLE_COLOR, OBSTACLE_ALPHA)
        self._tip_colors = [tuple(int(landmark_color(self.robot, t)[i:i + 2], 16) for i in (1, 3, 5))
                            for t in self.robot.description.tips]
        self.traces = fingertip_traces(self.robot, self.run.q)
        self.server = viser.ViserServer(host=host, port=port, label=f"tric: {Path(run_dir).name}", verbose=False)
        self.port = self.server.get_port()
        self.server.scene.set_up_direction("+z")
        cam = self.server.initial_camera  # from the front left, onto the workspace (tric.viz.render's overview)
        cam.position, cam.look_at = (1.55, -1.25, 1.05), (0.4, 0.0, 0.35)
        cam.fov = 50.0 * np.pi / 180.0
        self.server.scene.add_grid("/table", width=1.6, height=1.6, cell_size=0.1, position=(0.4, 0.0, 0.0))
        urdf = yourdfpy.URDF.load(str(getattr(self.robot, "path", None) or default_urdf_path()))
        self.urdf = ViserUrdf(self.server, urdf, root_node_name="/robot")
        self._order = self._joint_order(list(self.urdf.get_actuated_joint_names()))
        self._lock = threading.Lock()
        self._objects: list = []
        gui = self.server.gui
        gui.add_markdown(f"**{self.run.method or 'run'}**: {len(self.run.names)} scenes, "
                         f"{self.run.q.shape[1] - 1} control cycles")
        self.scene_dd = gui.add_dropdown("scene", self.run.names, initial_value=self.run.names[0])
        self.cycle = gui.add_slider("control cycle", 0, self.run.q.shape[1] - 1, 1, self.run.q.shape[1] - 1)
        self.play = gui.add_checkbox("play", False)
        self.show_traces = gui.add_checkbox("fingertip traces", True)
        self.info = gui.add_markdown("")
        self.scene_dd.on_update(lambda _: self.show_scene(self.scene_dd.value))
        self.cycle.on_update(lambda _: self.show_cycle(int(self.cycle.value)))
        self.show_traces.on_update(lambda _: self.show_scene(self.scene_dd.value))
        self.show_scene(self.run.names[0])
        self._stop = threading.Event()
        threading.Thread(target=self._player, daemon=True).start()

    def _joint_order(self, urdf_names: list) -> list:
        """Indices into q (``joint_names`` order) for viser's actuated-joint order."""
        missing = [n for n in urdf_names if n not in self.run.joint_names]
        if missing:
            raise ViewerError(f"joints {missing} of the URDF are not in the run's q ({self.run.joint_names})")
        return [self.run.joint_names.index(n) for n in urdf_names]

    @property
    def index(self) -> int:
        return self.run.names.index(self.scene_dd.value)

    def show_scene(self, name: str) -> None:
        """Target, obstacles and traces of scene ``name``; then the current cycle."""
        with self._lock:
            for h in self._objects:
                h.remove()
            self._objects = []
            b = self.run.names.index(name)
            sc = self.run.scenes[b]
            target_color, obstacle_color, obstacle_alpha = self._colors
            add = self.server.scene.add_mesh_trimesh
            self._objects.append(add("/scene/target", _shape_mesh(sc.target, target_color, 1.0)))
            for i, o in enumerate(sc.obstacles):
                self._objects.append(add(f"/scene/obstacle_{i}", _shape_mesh(o, obstacle_color, obstacle_alpha)))
            if self.show_traces.value:
                for k in range(3):
                    p = self.traces[b, k]
                    seg = np.stack([p[:-1], p[1:]], 1)
                    self._objects.append(self.server.scene.add_line_segments(
                        f"/scene/trace_{k}", seg, np.array(self._tip_colors[k], dtype=np.uint8),
                        thickness=2.5, thickness_units="screen"))
        self.show_cycle(int(self.cycle.value))

    def show_cycle(self, t: int) -> None:
        """The robot at control cycle ``t`` of the chosen scene, and the panel's numbers."""
        b = self.index
        t = int(np.clip(t, 0, self.run.q.shape[1] - 1))
        self.urdf.update_cfg(self.run.q[b, t][self._order])
        ok = bool(self.run.success[b])
        lines = [f"**{self.run.names[b]}**: grasp error {self.run.grasp_error[b]:.3f}, "
                 f"{'success' if ok else 'failure'}", "", f"cycle {t}:"]
        for key, text in (("f", "f"), ("target_distance", "fingertip distance (m)"), ("clearance", "clearance (m)")):
            if key in self.run.curves:
                lines.append(f"- {text}: {self.run.curves[key][b, t]:.4f}")
        self.info.content = "\n".join(lines)

    def _player(self) -> None:
        while not self._stop.is_set():
            if self.play.value:
                T = self.run.q.shape[1]
                self.cycle.value = (int(self.cycle.value) + 1) % T
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        self.server.stop()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description="Browser viewer of a tric run's evaluation rollouts (viser)")
    ap.add_argument("run_dir", help="a run directory with rollout.npz (train.py / evaluate.py)")
    ap.add_argument("--host", default="127.0.0.1", help="address to serve on (0.0.0.0: every interface)")
    ap.add_argument("--port", type=int, default=8080, help="port (0: any free one)")
    args = ap.parse_args(argv)
    try:
        viewer = RolloutViewer(args.run_dir, args.host, args.port)
    except ViewerError as exc:
        raise SystemExit(f"error: {exc}") from None
    print(f"tric viewer: http://{args.host}:{viewer.port}  (Ctrl-C to stop)", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        viewer.close()


if __name__ == "__main__":
    main()
