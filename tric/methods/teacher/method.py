"""The teacher as a registered method (:mod:`tric.methods.registry`): nothing to train; its
settings are the ``teacher`` group (:class:`tric.methods.teacher.controller.TeacherConfig`);
``python evaluate.py method=teacher`` scores it."""

from __future__ import annotations

from tric.methods.base import Method
from tric.methods.registry import register
from tric.methods.teacher.controller import TeacherConfig


def build(robot, settings: TeacherConfig):
    """The teacher's controller for ``robot`` with ``settings``."""
    from tric.methods.teacher.controller import TeacherMethod

    return TeacherMethod(robot, settings)


METHOD = register(Method("teacher", TeacherConfig, group="teacher", build=build))
