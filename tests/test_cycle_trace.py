"""The traced control cycle (tric.core.cycle_trace): the same rollouts as the eager cycle, to the
last bit, for every method; used where it should be; and the eager cycle wherever recording
fails or the replay would differ."""

from __future__ import annotations

import dataclasses
import warnings

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import tric.core.cycle_trace as ct
from tric.core.control import Task, rollout
from tric.core.scenes import batch, load_scene_set
from tric.methods.base import traceable
from tric.methods.teacher.controller import home_posture


@pytest.fixture(scope="module")
def env():
    from test_cycle_equivalence import method, setup  # the reference rollouts' robot, world, controller and methods

    robot, world, ctrl = setup()
    return robot, world, ctrl, method


def _roll(meth, scenes, world, ctrl, trace):
    sb = batch(scenes)
    merit = meth.merit_for(sb, world) if hasattr(meth, "merit_for") else None
    cfg = meth.control_for(ctrl) if hasattr(meth, "control_for") else ctrl
    q0 = home_posture().expand(len(scenes), -1).clone()
    return rollout(meth.tasks_for(sb, world), q0, world.robot, world.clearance_fn(sb), cfg, merit, trace=trace)


@pytest.fixture
def recorded(monkeypatch):
    """The results of every traced_advance call (None: the rollout ran eagerly)."""
    out = []
    real = ct.traced_advance

    def spy(*a, **k):
        r = real(*a, **k)
        out.append(r)
        return r

    monkeypatch.setattr(ct, "traced_advance", spy)
    return out


@pytest.mark.parametrize("name", ["teacher", "tric", "dpl"])
def test_traced_rollout_is_the_eager_rollout(env, recorded, name):
    """Bit for bit, on obstacle and cylinder scenes where the learned controllers' steps are cut by
    the safety layer (tests/data/cycle_reference.npz: the teacher's never are)."""
    robot, world, ctrl, method = env
    meth = method(name, robot)
    assert traceable(meth)
    obstacle, cylinder = load_scene_set("obstacle"), load_scene_set("cylinder_test")
    scenes = [obstacle[i] for i in (1, 2, 4)] + [cylinder[i] for i in (0, 3)]
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no fallback to the eager cycle
        traced = _roll(meth, scenes, world, cfg, True)
    assert len(recorded) == 1 and recorded[0] is not None
    assert recorded[0].buffered > 0  # the replay wrote its small intermediates into its arena (ct.buffered)
    eager = _roll(meth, scenes, world, cfg, False)
    for f in ("q", "min_clearance", "limit_margin", "step_fraction", "safety"):
        assert torch.equal(getattr(traced, f), getattr(eager, f)), f
    if name != "teacher":
        assert bool((eager.step_fraction < 1).any()) and bool(eager.safety.any())  # the safety layer acted


def test_short_rollouts_and_trace_off_run_eagerly(env, recorded, monkeypatch):
    robot, world, ctrl, method = env
    meth = method("teacher", robot)
    scenes = load_scene_set("validation")[:1]
    _roll(meth, scenes, world, dataclasses.replace(ctrl, steps=ct.MIN_STEPS - 1), True)
    assert recorded == [None]
    monkeypatch.setenv("TRIC_TRACE", "0")
    _roll(meth, scenes, world, dataclasses.replace(ctrl, steps=ct.MIN_STEPS), True)
    assert recorded == [None, None]


def _joint_task_method(world, make_r):
    """A method pulling every joint by ``make_r(q)`` (B, n) per cycle."""

    class M:
        traceable = True

        def tasks_for(self, sb, w):
            def tasks(kin, step):
                q = kin.q
                B, n = q.shape
                eye = torch.eye(n, dtype=q.dtype).expand(B, n, n)
                return [Task(eye, make_r(q), torch.full((B, 1), 10.0, dtype=q.dtype))]

            return tasks

    return M()


def test_a_replay_that_differs_falls_back_to_the_eager_cycle(env, recorded):
    """A task that draws random numbers each cycle replays other numbers: caught, run eagerly."""
    robot, world, ctrl, _ = env
    meth = _joint_task_method(world, lambda q: 0.01 * torch.rand(q.shape, dtype=q.dtype))
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    with pytest.warns(RuntimeWarning, match="replay differs"):
        ro = _roll(meth, load_scene_set("validation")[:2], world, cfg, True)
    assert recorded == [None] and ro.q.shape[1] == ct.MIN_STEPS + 1


def test_a_value_branch_is_caught_by_an_audit_and_the_rollout_rerun_eagerly(env, recorded):
    """A method that wrongly declares itself traceable: its task turns back once joint 0 passes
    0.05 rad (a Python branch on a value, frozen in the recording). An audited cycle sees the
    difference, and the rollout is run again with the eager cycle: the same result as eager."""
    robot, world, ctrl, _ = env

    def r(q):
        sign = 1.0 if bool(q[0, 0] < 0.05) else -1.0
        return sign * 0.01 * torch.ones_like(q)

    meth = _joint_task_method(world, r)
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    scenes = load_scene_set("validation")[:1]
    with pytest.warns(RuntimeWarning, match="cycle 10 differs from the eager cycle"):
        ro = _roll(meth, scenes, world, cfg, True)
    assert len(recorded) == 1 and recorded[0] is not None  # it was traced, then caught
    eager = _roll(meth, scenes, world, cfg, False)
    assert torch.equal(ro.q, eager.q) and float(eager.q[0, :, 0].max()) < 0.07  # the branch did turn back


def _turning_method(world, threshold):
    """Joint 0 pulled up by 0.01 rad a cycle until it passes ``threshold``, then back: the turn is a branch on a
    value written with ``any_true`` (the cheap side, all rows up, is right until a row passes)."""
    from tric.core.branches import any_true

    def r(q):
        past = q[:, :1] > threshold
        if any_true(past):
            return torch.where(past, -0.01, 0.01).to(q.dtype).expand_as(q).clone()
        return 0.01 * torch.ones_like(q)

    return _joint_task_method(world, r)


def test_a_guarded_branch_runs_the_eager_cycle_where_it_is_taken(env, recorded):
    """``any_true`` in a recorded cycle: the graph takes the cheap side and keeps the test as a guard. The cycles
    where it is True run eagerly (no audit sees a difference, no rerun); the rollout is the eager one, bit for bit,
    and the branch did turn back."""
    robot, world, ctrl, _ = env
    meth = _turning_method(world, 0.05)
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    scenes = load_scene_set("validation")[:2]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # neither a fallback nor a rerun
        ro = _roll(meth, scenes, world, cfg, True)
    traced = recorded[0]
    assert len(recorded) == 1 and traced is not None and traced.guards == 2  # this task's, the capsule normal's
    assert 0 < traced.eager_cycles < ct.MIN_STEPS
    eager = _roll(meth, scenes, world, cfg, False)
    assert torch.equal(ro.q, eager.q) and float(eager.q[0, :, 0].max()) < 0.07  # it turned back


def test_a_guard_true_where_the_cycle_is_recorded_runs_every_cycle_eagerly(env, recorded):
    """Recorded where the branch is already taken: the recording's own results took the cheap side, so not even
    cycle 0 uses them."""
    robot, world, ctrl, _ = env
    meth = _turning_method(world, -10.0)
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    scenes = load_scene_set("validation")[:1]
    ro = _roll(meth, scenes, world, cfg, True)
    traced = recorded[0]
    assert traced is not None and traced.eager_cycles == ct.MIN_STEPS
    eager = _roll(meth, scenes, world, cfg, False)
    assert torch.equal(ro.q, eager.q) and float(eager.q[0, -1, 0]) < 0.0


def test_any_true_eagerly_in_a_foreign_trace_and_in_a_recording(monkeypatch):
    import tric.core.branches as branches

    assert branches.any_true(torch.tensor([False, True])) is True
    assert branches.any_true(torch.tensor([False, False])) is False

    def f(x):
        with branches.guarded() as guards:
            took = branches.any_true(x > 0)
        return (torch.full((), float(took)),) + tuple(guards)

    def traced(x):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return torch.jit.trace(f, (x,), check_trace=False)

    x = torch.tensor([-1.0, 2.0])
    g = traced(x)
    took, guard = g(x)
    assert float(took) == 0.0 and bool(guard)  # the cheap side recorded, its guard True for x
    assert not bool(g(torch.tensor([-1.0, -3.0]))[1])
    monkeypatch.setattr(branches, "GUARDS", False)
    assert len(traced(x)(x)) == 1 and float(traced(x)(x)[0]) == 1.0  # the taken side, no guard
    monkeypatch.setattr(branches, "GUARDS", True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        outside = torch.jit.trace(lambda x: torch.full((), float(branches.any_true(x > 0))), (x,), check_trace=False)
    assert float(outside(torch.tensor([-1.0, -3.0]))) == 1.0  # a trace that is not a recording holds the side that is right everywhere


def test_audited_cycles():
    assert [s for s in range(401) if ct.audited(s)] == [1, 10, 100, 200, 300, 400]


def test_a_cycle_that_cannot_be_recorded_runs_eagerly(env, recorded):
    robot, world, ctrl, _ = env

    def r(q):
        if torch.jit.is_tracing():
            raise RuntimeError("this task cannot be traced")
        return 0.01 * torch.ones_like(q)

    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    with pytest.warns(RuntimeWarning, match="cannot be traced"):
        ro = _roll(_joint_task_method(world, r), load_scene_set("validation")[:1], world, cfg, True)
    assert recorded == [None] and ro.q.shape[1] == ct.MIN_STEPS + 1


def test_capsule_normal_for_intersecting_axes_survives_a_trace():
    """A trace recorded where the capsule axes do not meet still gives the eager fallback normal
    where they do (the geometry computes both under tracing)."""
    from tric.core.geometry.capsules import _capsule_capsule

    def normal(a1, b1, a2, b2):
        return _capsule_capsule(a1, b1, 0.01, a2, b2, 0.02, True)[3]

    z = torch.zeros(3, 2, dtype=torch.float64)
    a1, b1 = z.clone(), z.clone()
    a1[0], b1[0] = -1.0, 1.0                      # along x through the origin
    a2, b2 = z.clone(), z.clone()
    a2[1], b2[1] = -1.0, 1.0                      # along y
    a2[2], b2[2] = 0.5, 0.5                       # above: no intersection while recording
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = torch.jit.trace(normal, (a1, b1, a2, b2), check_trace=False)
    a2[2, 1] = b2[2, 1] = 0.0                     # second pair: the axes cross at the origin
    got = g(a1, b1, a2, b2)
    assert torch.equal(got, normal(a1, b1, a2, b2))
    assert torch.allclose(got[:, 1].abs(), torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))


def test_capsule_normal_of_intersecting_axes_is_a_guard_in_a_recording():
    """Under a recording (``guarded``) the graph keeps diff's own normal and returns the test: True where the axes
    meet (the replay is then discarded for the eager cycle), False elsewhere, where its normals are the eager ones."""
    from tric.core.branches import guarded
    from tric.core.geometry.capsules import _capsule_capsule

    def normal(a1, b1, a2, b2):
        with guarded() as guards:
            n = _capsule_capsule(a1, b1, 0.01, a2, b2, 0.02, True)[3]
        return (n,) + tuple(guards)

    z = torch.zeros(3, 2, dtype=torch.float64)
    a1, b1 = z.clone(), z.clone()
    a1[0], b1[0] = -1.0, 1.0
    a2, b2 = z.clone(), z.clone()
    a2[1], b2[1] = -1.0, 1.0
    a2[2], b2[2] = 0.5, 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        g = torch.jit.trace(normal, (a1, b1, a2, b2), check_trace=False)
    ops = {n.kind() for n in g.graph.nodes()}
    assert "aten::linalg_cross" not in ops and "aten::stack" in ops  # no fallback normal computed
    n, guard = g(a1, b1, a2 + 0.25, b2 + 0.25)
    assert not bool(guard) and torch.equal(n, _capsule_capsule(a1, b1, 0.01, a2 + 0.25, b2 + 0.25, 0.02, True)[3])
    a2[2, 1] = b2[2, 1] = 0.0  # second pair: the axes cross at the origin
    assert bool(g(a1, b1, a2, b2)[1])


def test_a_non_finite_task_is_the_controller_cores_error_not_a_trace_warning(env, recorded):
    """NaN in a traced cycle: no fallback warning; the step's error as without the trace."""
    robot, world, ctrl, _ = env
    meth = _joint_task_method(world, lambda q: torch.full_like(q, float("nan")))
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    errors = []
    for trace in (True, False):
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            with pytest.raises(FloatingPointError) as e:
                _roll(meth, load_scene_set("validation")[:1], world, cfg, trace)
        errors.append(str(e.value))
    assert recorded and recorded[0] is not None
    assert errors[0] == errors[1] and "not positive definite" in errors[0]


def test_the_recorded_shapes_are_constants_and_a_replay_of_other_shapes_is_refused(env, recorded):
    """The shape arithmetic a trace records (``aten::size``, ``NumToTensor``, ``Int``) is folded
    into constants (``_fix_shapes``), so the replay checks that its inputs have the recorded shapes."""
    from tric.core.control import _start

    robot, world, ctrl, method = env
    meth = method("teacher", robot)
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    _roll(meth, load_scene_set("validation")[:1], world, cfg, True)
    traced = recorded[0]
    assert traced is not None
    kinds = {n.kind() for n in traced.graph.graph.nodes()}
    assert not kinds & {"aten::size", "aten::Int", "prim::NumToTensor"}, kinds
    scenes = load_scene_set("validation")[:2]
    sb = batch(scenes)
    q0 = home_posture().expand(2, -1).clone()
    kin2 = _start(meth.tasks_for(sb, world), q0, robot, world.clearance_fn(sb), cfg, meth.merit_for(sb, world))[0]
    with pytest.raises(ValueError, match="shapes changed"):
        traced(kin2, 2)


def test_recordings_in_two_threads_keep_the_tracers_warnings_silenced(env, monkeypatch):
    """The restarts' rollouts record in threads (train.workers). ``warnings.catch_warnings`` swaps the process's
    filters, so a recording that ended first restored the filters under the other's trace and its TracerWarnings
    came through (seen in ``python train.py``'s output). The recordings are made one at a time; here the first
    thread's trace ends while the second's is under way, which let the second's warning through before."""
    import threading
    import time

    robot, world, ctrl, method = env
    real = torch._C._create_graph_by_tracing
    order = []

    def slow_trace(*a, **k):  # a long trace that warns at its end, as a real one warns on its way
        order.append(threading.current_thread().name)
        time.sleep(0.1 if len(order) == 1 else 0.8)  # the second warns after the first ended
        warnings.warn("a shape check frozen by the trace", torch.jit.TracerWarning)
        return real(*a, **k)

    monkeypatch.setattr(torch._C, "_create_graph_by_tracing", slow_trace)
    meth = method("teacher", robot)
    scenes = load_scene_set("validation")[:1]
    cfg = dataclasses.replace(ctrl, steps=ct.MIN_STEPS)
    errors = []

    def run():
        try:
            _roll(meth, scenes, world, cfg, True)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the main thread
            errors.append(exc)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first = threading.Thread(target=run, name="first")
        second = threading.Thread(target=run, name="second")
        first.start()
        time.sleep(0.05)  # the second starts while the first is recording
        second.start()
        first.join()
        second.join()
    assert not errors, errors
    assert len(order) == 2  # both recorded
    leaked = [str(w.message) for w in caught if issubclass(w.category, torch.jit.TracerWarning)]
    assert leaked == []


def _intermediates(x, y):
    """Fresh results read through views and after in-place writes, an ``empty`` written by an ``out=`` operator,
    and outputs that are fresh results, views of them and an ``empty``: what :func:`ct.buffered` must tell apart."""
    a = x * y
    c = (a + 1.0).transpose(0, 1)
    c.mul_(2.0)  # in place on a fresh result, read below
    e = torch.empty(4, 3, dtype=x.dtype)
    torch.mul(x, 3.0, out=e)
    chain = e
    for k in range(6):  # results that die at once: their bytes are reused
        chain = torch.sin(chain) * (k + 1.0)
    kept = torch.empty(4, 3, dtype=x.dtype)
    torch.add(x, y, out=kept)  # an empty that is returned
    view = (x - y)[1:]  # a view of a fresh result, returned
    return (c * a.sum(1)).sum() + chain.sum(), torch.cat([a.sum(1), a.sum(1)]), view, kept, a.amax()


def test_buffered_graph_gives_the_recordings_results_and_keeps_none_of_them():
    """Replayed with new inputs, the buffered graph gives the eager results bit for bit; no output lies in its
    arena (an earlier call's results are unchanged by later calls); the arena reuses the bytes of dead results."""
    g = torch.Generator().manual_seed(0)
    x, y = torch.rand(4, 3, generator=g, dtype=torch.float64), torch.rand(4, 3, generator=g, dtype=torch.float64)
    graph = ct.record(_intermediates, (x, y))
    fast, converted, arena = ct.buffered(graph.graph)
    kinds = [n.kind() for n in fast.graph.nodes()]
    assert converted >= 10 and "aten::empty" in kinds and kinds.count("aten::empty") == 1  # the returned one kept
    buffers = [v.toIValue() for n in fast.graph.nodes() if n.kind() == "prim::Constant" for v in n.outputs()
               if isinstance(v.type(), torch._C.TensorType)]
    buffers = [t for t in buffers if isinstance(t, torch.Tensor) and t.untyped_storage().data_ptr() == arena.data_ptr()]
    sizes = sum(-(-t.numel() * t.element_size() // 64) * 64 for t in buffers)
    assert 0 < arena.nbytes() < sizes  # dead results' bytes taken again
    results = []
    for _ in range(4):
        x, y = torch.rand(4, 3, generator=g, dtype=torch.float64), torch.rand(4, 3, generator=g, dtype=torch.float64)
        out = ct.play(fast, (x, y))
        ref = _intermediates(x, y)
        assert ct._equal(out, ref)
        assert not any(t.untyped_storage().data_ptr() == arena.data_ptr() for t in out)
        results.append((out, tuple(t.clone() for t in ref)))
    for out, ref in results:  # nothing written over by the calls after it
        assert ct._equal(out, ref)


@given(st.lists(st.tuples(st.integers(0, 30), st.integers(0, 8), st.integers(1, 5)), min_size=1, max_size=40))
@settings(max_examples=200, deadline=None)
def test_plan_never_overlaps_buffers_that_are_alive_together(spans):
    """Buffers alive at a common node (the one where one is written and another read counts) get disjoint bytes."""
    starts = [s for s, _, _ in spans]
    ends = [s + d for s, d, _ in spans]
    sizes = [64 * k for _, _, k in spans]
    offsets, top = ct._plan(sizes, starts, ends)
    for i in range(len(spans)):
        assert offsets[i] % 64 == 0 and offsets[i] + sizes[i] <= top
        for j in range(i):
            if starts[i] <= ends[j] and starts[j] <= ends[i]:
                assert offsets[i] + sizes[i] <= offsets[j] or offsets[j] + sizes[j] <= offsets[i], (i, j)
    assert top <= sum(sizes)


def test_a_recording_stays_out_of_torchscripts_global_compilation_unit(env, recorded):
    """``torch.jit.trace`` of a function keeps it, with the recording's constants (megabytes a rollout), in the
    global compilation unit for the life of the process; the rollouts' recordings are freed with them."""
    import gc
    import weakref

    robot, world, ctrl, method = env
    functions = len(torch.jit._state._python_cu.get_functions())
    _roll(method("teacher", robot), load_scene_set("validation")[:1], world,
          dataclasses.replace(ctrl, steps=ct.MIN_STEPS), True)
    assert recorded[0] is not None
    assert len(torch.jit._state._python_cu.get_functions()) == functions
    graph = weakref.ref(recorded[0].graph)
    recorded.clear()
    gc.collect()
    assert graph() is None


def _doubled_rows(x):
    return (x * 2.0)[1:] + 0.0, (x * 3.0)[1:]


def test_a_buffered_graph_whose_results_lie_in_its_arena_is_not_replayed(monkeypatch):
    """The check behind the conversion: taken for a new tensor, ``slice`` (a view) lets the returned view of a fresh
    result into the arena, where the next replay would write over it. The same values twice do not show that; the
    results' storage does, and the plain graph is replayed instead."""
    args = (torch.rand(4, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64),)
    expected = _doubled_rows(*args)
    graph = ct.record(_doubled_rows, args)
    chosen, converted = ct._checked(graph, args, expected)
    assert chosen is not graph and converted == 1  # x * 2.0: its slice is read by a new tensor, + 0.0
    monkeypatch.setattr(ct, "_FRESH", ct._FRESH | {"aten::slice"})
    fast, converted, _ = ct.buffered(graph.graph)
    assert converted == 2 and ct._equal(ct.play(fast, args), expected)  # the values alone look right
    assert ct._checked(graph, args, expected) == (graph, 0)
