"""The method protocol: what the runs need of a method, as one :class:`Method` record per method.

A method is a folder under ``tric/methods/`` whose ``method.py`` registers one or more
:class:`Method` records with :func:`tric.methods.registry.register`, plus (for a trained method)
one ``conf/model/NAME.yaml`` whose ``name:`` is the registered name. The runs
(:mod:`tric.runs`) never compare method names: they look the record up
(:func:`tric.methods.registry.get`) and call it.

* :attr:`Method.settings`: the dataclass of its config group (``model.*`` for a trained method,
  ``teacher.*`` for the teacher), parsed once at the entry point (:meth:`Method.parse`);
* :attr:`Method.fit`: how to train it on the data set (``None``: nothing to train, e.g. the teacher);
* :attr:`Method.build`: how to make its controller from its settings alone (untrained methods);
* :attr:`Method.rebuild`: how to make its controller from a checkpoint's ``model`` hyper-parameters,
  ``state_dict`` and feature preprocessing (trained methods; the checkpoint's ``method`` entry is
  the registered name).

A controller is any object with ``name``, ``tasks_for(sb, world)`` and optionally
``merit_for(sb, world)`` (:func:`tric.runs.evaluation.run_method`) and ``control_for(ctrl)`` (its own
controller settings, e.g. a finger prior: :func:`method_control`); a trained one also has ``pre``
(its :class:`tric.core.features.FeaturePreprocessor`) and ``features`` (its
:class:`tric.core.features.TaskFeatures`: the restarts are compared on them,
:func:`tric.runs.selection.imitation_error`). A controller whose tasks and merit are tensor
functions of the cycle's kinematics alone (no branch on tensor values, no use of the cycle
index) sets ``traceable = True``, and its rollouts replay each cycle from a TorchScript trace
(:func:`traceable`, :mod:`tric.core.cycle_trace`).
"""

from __future__ import annotations

import copy
import dataclasses
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import torch


@dataclass(frozen=True)
class ModelSettings:
    """The ``model.*`` keys every trained method reads: the feature preprocessing (Sec. 4.1).

    A method's own settings dataclass derives from this one and adds its keys.
    """

    prune_threshold: float = 0.98   # correlation above which a feature is redundant (Sec. 4.1)
    range_floor: float = 0.0        # m: features with a smaller range are divided by it (FeaturePreprocessor)


@dataclass(frozen=True)
class LossConfig:
    """``conf/loss/default.yaml``: the weights of Eq. (11) and how the terms are averaged."""

    alpha_n: float = 2.0     # Eq. (11): weight of L_n (Eq. 13)
    alpha_g: float = 0.4     # Eq. (11): weight of L_g (Eq. 16)
    alpha_w: float = 0.001   # Eq. (11): weight of the L1 term
    reduction: str = "mean"  # mean or sum over the samples

    @classmethod
    def from_dict(cls, d) -> "LossConfig":
        from tric.core.settings import checked_fields

        return cls(**checked_fields(cls, d, "loss"))


@dataclass(frozen=True)
class TrainConfig:
    """``conf/train/default.yaml``: the training loop around a method's fit."""

    iterations: int = 100        # optimiser iterations (TRIC: L-BFGS, the paper's 100)
    restarts: int = 1            # initialisations trained; the best imitation is kept (tric.runs.selection)
    offending_rounds: int = 0    # TRIC: retrain with the controller's rollouts as extra samples
    offending_states: int = 10   # rollout states per scene added in each round
    offending_at: str = "every_step"  # where they are weighed: every step (Eq. 14) or the final step only (Eq. 6-7)
    offending_weight: float = 1.0     # multiplies their weights
    offending_keep: str = "last"      # last: the last round's fit; best: the round (0: no offending samples) whose controller ends closest to the demonstrations
    cache: bool = False          # reuse an identical earlier fit (tric.runs.fitting.fit_cache_path)
    threads: int | None = 1      # torch threads of the optimiser's large products (None: the cores; tric.runs.settings resolves null)
    workers: int | None = None   # restarts trained at a time (None: the cores in a single run; tric.runs.settings.restart_workers)

    @classmethod
    def from_dict(cls, d) -> "TrainConfig":
        from tric.core.settings import checked_fields

        out = cls(**checked_fields(cls, d, "train"))
        if out.restarts < 1:
            raise ValueError(f"train.restarts={out.restarts} must be >= 1")
        if out.threads is not None and int(out.threads) < 1:
            raise ValueError(f"train.threads={out.threads} must be >= 1 (or null)")
        if out.workers is not None and int(out.workers) < 1:
            raise ValueError(f"train.workers={out.workers} must be >= 1 (or null)")
        return out


def method_control(method, ctrl):
    """The controller settings ``method``'s rollouts run with: its ``control_for(ctrl)`` where it has
    one (a learned controller with its own finger prior, ``model.contact_margin``), else ``ctrl``.
    Every rollout of a method (the evaluator, the restart selection, the planner) goes through it."""
    own = getattr(method, "control_for", None)
    return ctrl if own is None else own(ctrl)


def final_features(ds) -> torch.Tensor:
    """(N, D) raw features of each demonstration's last recorded state (``ds``: a :class:`tric.runs.dataset.DemoSet`)."""
    return ds.y[torch.arange(ds.N), ds.lengths]


def end_distance(method, q_end: torch.Tensor, object_pose: torch.Tensor, ds) -> torch.Tensor:
    """(N,) distance in the preprocessed task space between ``q_end`` (N, dof), where a trained controller's rollout
    ended on each demonstration's scene (target poses ``object_pose``, (N, 4, 4)), and that demonstration's last
    state: the imitation error the restarts are chosen by (:func:`tric.runs.selection.imitation_error`) and TRIC's
    offending rounds are compared by (``train.offending_keep=best``).

    ``method`` has ``features`` (:class:`tric.core.features.TaskFeatures`) and ``pre``
    (:class:`tric.core.features.FeaturePreprocessor`); ``ds`` is the :class:`tric.runs.dataset.DemoSet` trained on.
    """
    y_end = method.pre.transform(method.features(q_end, object_pose))
    y_demo = method.pre.transform(final_features(ds).to(y_end))
    return torch.linalg.vector_norm(y_end - y_demo, dim=-1)


def frozen_copy(module: torch.nn.Module) -> torch.nn.Module:
    """A copy of a trained ``module`` whose parameters need no gradient: what a controller holds, so
    that a traced cycle may record the weights as constants, and later changes to the trained
    module (further training) do not reach a controller made from it."""
    return copy.deepcopy(module).requires_grad_(False)


def traceable(method) -> bool:
    """Whether ``method``'s rollouts may run from a traced cycle (its ``traceable`` attribute, default False)."""
    return bool(getattr(method, "traceable", False))


@contextmanager
def intra_op_threads(n: int | None):
    """torch's intra-op threads set to ``n`` (None: unchanged) inside the block, restored after.

    For a method's optimiser (``train.threads``), while the controller's rollouts, many small
    batched steps, keep the run's own setting. A product split over more threads may sum in
    another order: the fit can differ in its last bits, and an L-BFGS run amplifies that, so
    ``train.threads`` is part of the fit cache key.
    """
    before = torch.get_num_threads()
    if n is not None and int(n) != before:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        if torch.get_num_threads() != before:
            torch.set_num_threads(before)


@dataclass(frozen=True)
class FitContext:
    """Everything one training of a method sees (built by :func:`tric.runs.fitting.fit_method`).

    Attributes
    ----------
    robot, world :
        :class:`tric.core.robot.Robot`, :class:`tric.core.world.World`.
    ds :
        The demonstrations trained on (:class:`tric.runs.dataset.DemoSet`).
    pre :
        The fitted :class:`tric.core.features.FeaturePreprocessor`.
    M : int
        Noisy samples per step used (``data.M``).
    settings :
        The method's settings (an instance of :attr:`Method.settings`).
    loss, train : LossConfig, TrainConfig
    ctrl :
        The run's :class:`tric.core.control.ControllerConfig`.
    seed : int
        This restart's initialisation seed.
    callback : callable or None
        Per-iteration progress callback (``callback(iteration, history, seconds, evaluations)``).
    rollout : callable
        ``rollout(controller) -> Rollout``: the controller rolled out on the training scenes from
        the home posture with ``ctrl`` (for methods that train on their own rollouts).
    """

    robot: Any
    world: Any
    ds: Any
    pre: Any
    M: int
    settings: Any
    loss: LossConfig
    train: TrainConfig
    ctrl: Any
    seed: int
    callback: Callable | None = None
    rollout: Callable | None = None


@dataclass
class Fit:
    """What one training returns: the controller and what its checkpoint holds.

    ``hparams`` (plain numbers) and ``state_dict`` (tensors) are what :attr:`Method.rebuild`
    gets back from the checkpoint; ``history`` has ``"total"`` (a list, last = final loss) or
    ``"final_loss"``.
    """

    controller: Any
    hparams: dict
    state_dict: dict
    history: dict


@dataclass(frozen=True)
class Method:
    """One registered method (see the module docstring).

    Attributes
    ----------
    name : str
        The registered name: ``model.name`` in ``conf/model/*.yaml`` (trained methods), ``method=``
        of ``evaluate.py`` (untrained ones), the checkpoint's ``method`` entry, ``method.name`` of
        the controller and the results.
    settings : dataclass type
        The settings of its config group; its fields are the keys the group accepts.
    group : str
        The config group the settings come from: ``"model"`` or (the teacher) ``"teacher"``.
    fit : callable, optional
        ``fit(ctx: FitContext) -> Fit``. None: nothing to train.
    rebuild : callable, optional
        ``rebuild(robot, hparams: dict, state_dict: dict, pre) -> controller``; raises ValueError
        or KeyError when the entries do not fit together.
    build : callable, optional
        ``build(robot, settings) -> controller`` for an untrained method.
    iterations : callable, optional
        ``iterations(settings, train: TrainConfig) -> int``: the progress bar's length per restart
        (a method whose fit calls ``ctx.callback`` once per iteration).
    validate : callable, optional
        ``validate(settings) -> None``: cross-field checks, raising ValueError naming the key.
    """

    name: str
    settings: type
    group: str = "model"
    fit: Callable | None = None
    rebuild: Callable | None = None
    build: Callable | None = None
    iterations: Callable | None = None
    validate: Callable | None = None

    @property
    def trained(self) -> bool:
        """Whether it is trained on the demonstrations (``train.py model=NAME``)."""
        return self.fit is not None

    @property
    def keys(self) -> frozenset:
        """The keys its config group accepts (``name`` included for ``model``)."""
        fields = {f.name for f in dataclasses.fields(self.settings)}
        return frozenset(fields | ({"name"} if self.group == "model" else set()))

    def parse(self, d: Mapping | None):
        """Its settings from the plain config group ``d`` (``name`` dropped); ValueError naming the key."""
        d = {k: v for k, v in dict(d or {}).items() if k != "name" or self.group != "model"}
        unknown = set(d) - set(self.keys)
        if unknown:
            raise ValueError(f"unknown setting(s) {sorted(unknown)} for {self.name}; known: {sorted(self.keys)}")
        from_dict = getattr(self.settings, "from_dict", None)
        out = from_dict(d) if from_dict is not None else self.settings(**d)
        if self.validate is not None:
            self.validate(out)
        return out
