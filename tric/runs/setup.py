"""What every job starts with: threads, the robot and its world, the run directory, the run's story."""

from __future__ import annotations

import logging
from pathlib import Path

import pytorch_kinematics  # noqa: F401 - the robot's libraries (Robot.load imports them) loaded with the scripts'
import torch
import yourdfpy  # noqa: F401 - imports, while the collector is paused, and frozen with them (tric.core.collector)

from tric.core.collector import freeze
from tric.core.robot import Robot
from tric.core.world import World

log = logging.getLogger("tric.runs.jobs")
"""The run's story (Hydra writes it to ``<run dir>/train.log`` / ``evaluate.log`` and the console)."""


def say(text: str) -> None:
    """Log ``text``; print it too when no logging handler is set up (outside a Hydra app)."""
    log.info(text)
    if not logging.getLogger().handlers:
        print(text, flush=True)


def output_dir(out_dir=None) -> Path:
    """``out_dir``, else Hydra's run directory, else the current folder."""
    if out_dir is not None:
        return Path(out_dir)
    try:
        from hydra.core.hydra_config import HydraConfig

        return Path(HydraConfig.get().runtime.output_dir)
    except Exception:  # noqa: BLE001 - outside a Hydra app
        return Path.cwd()


def setup(s, description=None):
    """Threads, robot and world of :class:`tric.runs.settings.RunSettings` ``s`` (or a raw config);
    ``description`` (a :class:`tric.core.description.RobotDescription`) instead of the ``robot`` group's."""
    from tric.runs.settings import RunSettings, plain, robot_settings

    if isinstance(s, RunSettings):
        threads, desc = s.threads, s.robot
    else:
        threads, desc = int(plain(s).get("threads", 1)), robot_settings(s.robot if hasattr(s, "robot") else s["robot"])
    torch.set_num_threads(threads)
    robot = Robot.load(description=desc if description is None else description)
    world = World(robot)
    freeze()  # what loading the robot made, out of later garbage collections (tric.core.collector)
    return robot, world


def checkpoint_robot(s):
    """The description a ``checkpoint=`` run was trained with when it names another robot than the
    ``robot`` group (the description travels with the checkpoint), else None."""
    if not s.checkpoint:
        return None
    from tric.runs.checkpoint import robot_description

    desc = robot_description(s.checkpoint)
    if desc is None or desc.name == s.robot.name:
        return None
    log.info("robot: %s, from the checkpoint's robot description (not robot=%s)", desc.name, s.robot.name)
    return desc
