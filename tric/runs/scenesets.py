"""Which scenes a run trains and is evaluated on, from its settings."""

from __future__ import annotations

from tric.core.scenes import check_scenes_for_robot, grid_subset, load_scene_file, load_scene_set
from tric.runs.dataset import DataConfig
from tric.runs.schema import ConfigError


def training_scenes(s, dcfg: DataConfig):
    """The scenes of the ``scene`` set of :class:`tric.runs.settings.RunSettings` ``s``, and their ``data.N`` subset.

    Returns
    -------
    scenes : list of Scene (the whole set), used : list of Scene (the first / the grid's nested ``N``)
    """
    scenes = load_scene_set(s.scene)
    N = int(dcfg.N)
    if s.scene.get("kind") == "grid":
        if N not in (3, 9, 27):
            raise ConfigError(f"data.N={N}: the grid's documented subsets are 3, 9 and 27")
        return scenes, grid_subset(scenes, N)
    if N > len(scenes):
        raise ConfigError(f"data.N={N} but scene set '{s.scene.get('name')}' has {len(scenes)} scenes")
    return scenes, scenes[:N]


def eval_scenes(s, default=None, robot=None):
    """The evaluation scenes: ``eval.scenes_file``, else ``default`` (a scene config), else ``eval.scenes``.

    ``eval.scenes=heldout``: the training scenes that ``data.holdout`` leaves out. With ``robot``,
    scenes out of its reach or inside its base are refused
    (:func:`tric.core.scenes.check_scenes_for_robot`).
    """
    e = s.eval
    if e.scenes_file:
        scenes, source = load_scene_file(e.scenes_file), e.scenes_file
    elif default is not None:
        scenes, source = load_scene_set(default), f"scene set '{default.get('name', '?')}'"
    elif e.scenes == "heldout":  # the training scenes that data.holdout leaves out (a split of the training set)
        if s.data is None:
            raise ConfigError("eval.scenes=heldout is a setting of train.py (the held-out training scenes)")
        scenes, source = s.data.split(training_scenes(s, s.data)[1])[1], "the held-out training scenes"
        if not scenes:
            raise ConfigError("eval.scenes=heldout needs data.holdout >= 2 (the demonstrations left out of training)")
    else:
        scenes, source = load_scene_set(e.scenes), f"scene set '{e.scenes}'"
    if robot is not None:
        check_scenes_for_robot(scenes, robot, source)
    return scenes
