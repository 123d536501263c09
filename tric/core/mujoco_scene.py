"""The robot and a scene in MuJoCo: the pieces the physics hold test (:mod:`tric.core.physics`) and the
planner's validity checker (:mod:`tric.core.geometry.mujoco_validity`) share.

* :func:`robot_spec`: the robot's URDF as a ``mujoco.MjSpec`` with its static bodies kept (the
  landmark frames and every link the collision model hangs a capsule on), with one clear error
  when MuJoCo cannot read the file or its model lacks an actuated joint;
* :func:`geom` and :func:`quat`: a project primitive (:mod:`tric.core.geometry` conventions) as a
  MuJoCo geom type, size and orientation; :func:`obstacles`: a scene's valid obstacle slots;
* :func:`mimic_joints` and :func:`set_posture`: the actuated joints' values written to ``qpos``,
  the mimicked joints (the URDF's ``<mimic>``, MuJoCo's joint equalities) set from their leaders.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tric.core.geometry import BOX, CYLINDER


def robot_spec(robot, who: str, hint: str = ""):
    """``mujoco.MjSpec`` of ``robot``'s URDF file, static bodies kept (``fusestatic = False``).

    ``who`` starts every error message (e.g. ``"physics"``); ``hint`` ends the one for a file
    MuJoCo cannot read. Raises ``ValueError`` for a robot not loaded from a file, a file MuJoCo
    cannot read, or a model without one of ``robot.joint_names``.
    """
    import mujoco

    path = Path(str(robot.path))
    if not path.is_file():
        raise ValueError(f"{who}: the robot must be loaded from a URDF file (got {str(path)!r})")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # MuJoCo's own message, e.g. a mesh it cannot find
        raise ValueError(f"{who}: MuJoCo cannot load {path}: {one_line(exc)}{hint}") from None
    spec.compiler.fusestatic = False
    names = [j.name for j in spec.joints]
    missing = [j for j in robot.joint_names if j not in names]
    if missing:
        raise ValueError(f"{who}: MuJoCo's model of {path} lacks the joints {missing}")
    return spec


def one_line(exc: Exception) -> str:
    """An exception's message on one line (MuJoCo's span several)."""
    return " ".join(str(exc).split())


def quat(R: np.ndarray) -> np.ndarray:
    """(4,) MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    import mujoco

    qv = np.zeros(4)
    mujoco.mju_mat2Quat(qv, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return qv


def geom(code: int, size: np.ndarray):
    """MuJoCo geom type and size from a project primitive (``tric.core.geometry`` conventions)."""
    import mujoco

    if code == BOX:
        return mujoco.mjtGeom.mjGEOM_BOX, [size[0] / 2, size[1] / 2, size[2] / 2]
    if code == CYLINDER:
        return mujoco.mjtGeom.mjGEOM_CYLINDER, [size[0], size[1] / 2, 0.0]
    return mujoco.mjtGeom.mjGEOM_SPHERE, [size[0], 0.0, 0.0]


def obstacles(sb, i: int) -> list:
    """``(code, pose (4, 4), size (3,))`` of scene ``i``'s valid obstacle slots (numpy, float64)."""
    valid = sb.obstacle_valid[i].cpu().numpy()
    code = sb.obstacle_code[i].cpu().numpy()
    pose = sb.obstacle_pose[i].detach().cpu().double().numpy()
    size = sb.obstacle_size[i].detach().cpu().double().numpy()
    return [(code[k], pose[k], size[k]) for k in range(len(valid)) if valid[k]]


def mimic_joints(model) -> list:
    """``(qpos address, leader's qpos address, c0, c1)`` of every joint equality: q = c0 + c1 q_leader."""
    import mujoco

    out = []
    for e in range(model.neq):
        if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT:
            j1, j2 = model.eq_obj1id[e], model.eq_obj2id[e]
            c = model.eq_data[e]
            out.append((model.jnt_qposadr[j1], model.jnt_qposadr[j2], c[0], c[1]))
    return out


def set_posture(data, qadr: np.ndarray, mimic: list, q: np.ndarray) -> None:
    """``data.qpos`` at the actuated joints' values ``q`` (at ``qadr``), the mimicked joints from :func:`mimic_joints`."""
    data.qpos[qadr] = q
    for a, lead, c0, c1 in mimic:
        data.qpos[a] = c0 + c1 * data.qpos[lead]
