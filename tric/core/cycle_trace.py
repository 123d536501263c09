"""The control cycle as a TorchScript trace: the same operator calls without the Python around them.

A cycle of :func:`tric.core.control.rollout` up to its safety check (the method's tasks, the
step, the merit over the step fractions, FK and the distances of the chosen candidate:
:func:`tric.core.control._advance`) is about 700 small tensor operations for one scene. Run
eagerly, each costs its Python call as well as its kernel. :func:`traced_advance` records the
cycle once per rollout with TorchScript's tracer (:func:`record`), drops the operators that recompute
what is already computed or known (:data:`_PASSES`), and replays the graph in TorchScript's
interpreter with its graph optimisations off (:func:`torch.jit.optimized_execution`). So every cycle
calls the same ATen kernels with the same arguments as the eager code, which gives the same numbers
to the last bit, not merely close ones. A rollout is discontinuous in
rounding-size changes (``benchmarks/cycle_sensitivity.py``), so anything less would not be the
same controller. Where the replay gives the same bits with them, the graph's small intermediates
are written into one preallocated arena instead of allocated per operator (:func:`buffered`): the
same kernels through their ``out=`` overloads, without the allocations (about 0.2 us of an
operator's 0.5-0.7 us on small tensors).

What a trace cannot see, and how each is handled:

* Branches on tensor values are frozen as they went during the recording. The cycle's code
  has none on the common path (the safety check's backtracking stays outside, in Python). Where
  the geometry branches (the capsule normal of intersecting axes), the test is
  :func:`tric.core.branches.any_true`: the recording takes the cheap side and keeps the test as
  a guard, which the graph returns beside the cycle's results; a replay in which a guard is
  True is discarded for the eager cycle (counted in ``eager_cycles``). A method declares that
  its tasks and merit have no such branch, and do not use the cycle index, with
  ``traceable = True``.
* The recording is checked: replayed on the inputs it was recorded from, it must give exactly
  the tensors the eager cycle gave. If it does not, or if recording raises, the rollout runs
  eagerly (with a warning naming the reason).
* The replay is audited: at the cycles of :func:`audited` (1, 10, 100, then every 100th) the
  eager cycle runs beside it, and any difference in any bit raises :class:`TraceMismatch`, on
  which :func:`tric.core.control.rollout` warns and runs the whole rollout again eagerly. A
  method that declared itself traceable but branches on values is caught where a branch went
  the other way by an audited cycle; between audits it is not, which is why ``traceable`` stays
  a method's own declaration.
* Constants (the scene batch, a cost's weights) are baked into the recording, which is why it is
  made per rollout and never kept. So are the shapes (:func:`_fix_shapes`): a rollout's tensors
  keep theirs, and a replay is given inputs of the recorded shapes only.

Recording costs about 0.1 s per rollout on this project's 2-core machine and saves about 1 ms
per cycle for one scene (``benchmarks/bench_pipeline.py``, BENCHMARKS.md), so rollouts shorter
than :data:`MIN_STEPS` cycles run eagerly. ``TRIC_TRACE=0`` turns the trace off everywhere (the
eager cycle is the reference). TorchScript is deprecated upstream; where a future torch cannot
trace, recording fails and the rollouts run eagerly, with the same numbers.
"""

from __future__ import annotations

import os
import threading
import warnings
from typing import Callable

import torch

from tric.core.branches import guarded
from tric.core.kinematics import Clearance, Kinematics


def _fix_shapes(graph) -> None:
    """Each ``aten::size`` of ``graph`` replaced by the size the trace recorded, so that constant
    propagation folds the shape arithmetic a trace records on them (``size``, ``NumToTensor``,
    0-dimensional products, ``Int``, the shape lists of ``reshape`` and ``view``) into constants."""
    for node in list(graph.nodes()):
        if node.kind() != "aten::size":
            continue
        args = list(node.inputs())
        sizes = args[0].type().sizes() if isinstance(args[0].type(), torch._C.TensorType) else None
        if sizes is None or any(s is None for s in sizes):
            continue
        if len(args) == 1:
            value = [int(s) for s in sizes]
        else:
            dim = args[1].toIValue()
            if not isinstance(dim, int):
                continue
            value = int(sizes[dim])
        with graph.insert_point_guard(node):
            node.output().replaceAllUsesWith(graph.insertConstant(value))


_PASSES = ("_jit_pass_cse", "_jit_pass_constant_propagation", "_jit_pass_dce")
"""Graph passes that remove operators without changing a result: common subexpressions (the same
operator on the same inputs computed twice), operators whose inputs are all constants (computed
once, by the same kernels), and dead code. None of them reorders or fuses arithmetic, as the
executor's own optimisations (off) and inductor would."""

_FRESH = frozenset("aten::" + k for k in (
    "abs", "add", "addcmul", "addmm", "addmv", "amax", "amin", "argmin", "bitwise_not", "bmm", "cat", "clamp",
    "clamp_min", "cos", "cross", "div", "eq", "exp", "gather", "ge", "gt", "index", "index_select", "le",
    "linalg_cross", "linalg_vector_norm", "lt", "mean", "minimum", "mm", "mul", "ne", "neg", "pow", "reciprocal",
    "rsub", "sigmoid", "sin", "sqrt", "stack", "sub", "sum", "where"))
"""Operators whose result is always a new tensor (never a view of an input, never an input itself) and whose
``out=`` overload is the same kernel (ATen's structured kernels share one implementation): those that
:func:`buffered` gives preallocated outputs."""

_EMPTY = frozenset(("aten::empty", "aten::new_empty"))
"""Operators that only allocate (their contents undefined until written): :func:`buffered` replaces them by a buffer."""

BUFFER_MAX_BYTES = 32768
"""The largest intermediate that :func:`buffered` preallocates. For small tensors allocating is a sizeable part of
an operator (about 0.2 us of 0.5-0.7 us in the interpreter: ``benchmarks/cycle_products.py``'s arena rows); for
large ones the kernel dominates, and the allocator's recently freed (cache-warm) memory serves them as well as a
planned arena of many would (a buffer apiece, out of cache, costs several times an allocation there)."""

BUFFERS = True
"""Whether :func:`traced_advance` replays :func:`buffered` graphs (``benchmarks/cycle_products.py`` compares both)."""

_ALIGN = 64  # bytes: the CPU allocator's alignment (c10's), so every buffer starts where an allocation would

MIN_STEPS = 100
"""Rollouts of fewer cycles run eagerly: recording would cost more than it saves."""

_RECORDING = threading.Lock()
"""Held while a cycle is recorded (:func:`traced_advance`): ``warnings.catch_warnings`` is not thread-safe."""


class TraceMismatch(RuntimeError):
    """A replayed cycle differed from the eager cycle on the same kinematics."""


def audited(step: int) -> bool:
    """Whether cycle ``step`` of a traced rollout is also run eagerly and compared: 1, 10, 100, 200, ..."""
    return step in (1, 10) or (step > 0 and step % 100 == 0)


def _same(x: torch.Tensor, y: torch.Tensor) -> bool:
    """Equal in every element, NaN where the other is NaN (a non-finite cycle is the controller
    core's error to report, not a difference between the traced and the eager cycle)."""
    if x.shape != y.shape or x.dtype != y.dtype:
        return False
    if torch.equal(x, y):
        return True
    if not x.is_floating_point():
        return False
    nx = torch.isnan(x)
    return torch.equal(nx, torch.isnan(y)) and torch.equal(x[~nx], y[~nx])


def _equal(a, b) -> bool:
    return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))


def _outputs(dq, checks, new) -> tuple:
    """The cycle's tensors in a fixed order: the step, the safety layer's checks, the new kinematics."""
    return (dq,) + tuple(checks) + tuple(x for x in _flat(new) if x is not None)


def enabled() -> bool:
    """False with ``TRIC_TRACE=0`` in the environment (the default: on)."""
    return os.environ.get("TRIC_TRACE", "1").strip() not in ("0", "false", "no", "off")


def _flat(kin: Kinematics) -> tuple:
    """``kin``'s tensors in a fixed order, None where absent: q, T, z, o, d, J."""
    cl = kin.clearance
    return (kin.q, kin.T, kin.z, kin.o) + ((None, None) if cl is None else (cl.d, cl.J))


def _kinematics(full, kind) -> Kinematics:
    q, T, z, o, d, J = full
    return Kinematics(q, T, z, o, None if d is None else Clearance(d, J, kind))


class _Traced:
    """``advance(kin, step) -> (dq, checks, new)`` replayed from a recording made at ``kin``;
    ``eager(kin, step)`` is the cycle it replays, run beside it on the :func:`audited` cycles."""

    def __init__(self, graph, pattern_in, pattern_out, kind, checks, first, eager, guards=0, buffered=0):
        self.graph, self.pattern_in, self.pattern_out, self.kind = graph, pattern_in, pattern_out, kind
        self.buffered = buffered  # the graph's operators that write into its arena (:func:`buffered`; 0: none)
        self.checks = checks  # the checks' tuple type (tric.core.control.CycleChecks)
        self._n_checks = len(checks._fields)
        self._first = first  # the recorded cycle's own (eager) results: cycle 0 needs no replay (None: it does)
        self.eager = eager
        self.guards = guards  # the graph's last outputs: tric.core.branches' guards
        self.eager_cycles = 0  # replays discarded for the eager cycle because a guard was True

    @property
    def operators(self) -> int:
        """ATen operators in the recorded graph (after :data:`_PASSES`): what each replay calls."""
        return sum(1 for n in self.graph.graph.nodes() if n.kind().startswith("aten::"))

    def __call__(self, kin: Kinematics, step: int):
        full = _flat(kin)
        if tuple(None if x is None else x.shape for x in full) != self.pattern_in:
            raise ValueError("traced control cycle: the kinematics' fields or their shapes changed during the rollout")
        if self._first is not None:
            out, self._first = self._first, None
        else:
            out = play(self.graph, tuple(x for x in full if x is not None))
            if self.guards:
                out, guards = out[:-self.guards], out[-self.guards:]
                if any(bool(g) for g in guards):  # the eager cycle takes a branch the recording did not
                    self.eager_cycles += 1
                    out = _outputs(*self.eager(kin, step))
        if audited(step) and not _equal(out, _outputs(*self.eager(kin, step))):
            raise TraceMismatch(f"traced control cycle {step} differs from the eager cycle")
        dq, *rest = out
        n = self._n_checks
        it = iter(rest[n:])
        return dq, self.checks(*rest[:n]), _kinematics([next(it) if p else None for p in self.pattern_out], self.kind)


def record(fn: Callable, args: tuple):
    """``fn(*args)`` recorded by TorchScript's tracer, its shapes fixed (:func:`_fix_shapes`) and
    :data:`_PASSES` run: a graph that :func:`play` replays with the same kernels and arguments.

    The recording is :func:`torch.jit.trace`'s graph, taken from the tracer directly
    (``torch._C._create_graph_by_tracing``, as ``torch.jit._get_trace_graph`` does) and held by a function
    of its own: ``torch.jit.trace`` of a function would also keep it, with its constants (the scene batch,
    a cost's weights; about 5 MB a recording of one scene), in TorchScript's global compilation unit for
    the life of the process. This one is freed with the rollout.

    The shape checks on the way (``x.shape == (4, 4)``, ``len(pairs)``) hold for the inputs'
    shapes, which a replay keeps, so the tracer's warnings about them are silenced.
    """
    from torch.jit._trace import _create_interpreter_name_lookup_fn

    # one recording at a time: catch_warnings swaps the process's filters, so two threads' recordings
    # (train.workers) would restore each other's and let the tracer's warnings through
    with _RECORDING, warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        graph, _ = torch._C._create_graph_by_tracing(fn, args, _create_interpreter_name_lookup_fn(0), True, False)
    _fix_shapes(graph)
    for name in _PASSES:  # before the first call: the executor plans the graph then
        pass_ = getattr(torch._C, name, None)
        if pass_ is not None:
            pass_(graph)
    return torch._C._create_function_from_graph("cycle", graph)


def _plan(sizes: list, starts: list, ends: list) -> tuple[list, int]:
    """Byte offsets for buffers of ``sizes`` live from node ``starts[k]`` to node ``ends[k]`` (first fit: a
    buffer takes the lowest offset that no live buffer overlaps), and the arena's size. A buffer is free for
    reuse only after the last node that reads it, so no operator writes where one of its inputs lies."""
    offsets, live, top = [0] * len(sizes), [], 0
    for k in sorted(range(len(sizes)), key=lambda k: starts[k]):
        live = sorted(x for x in live if x[2] >= starts[k])
        pos = 0
        for off, size, _ in live:
            if pos + sizes[k] <= off:
                break
            pos = max(pos, off + size)
        offsets[k] = pos
        live.append((pos, sizes[k], ends[k]))
        top = max(top, pos + sizes[k])
    return offsets, top


def _out_overload(node) -> bool:
    """Whether ``node``'s operator resolved to an ``out=`` overload (``aten::mul.out``, ``aten::sum.IntList_out``)."""
    try:
        name = str(node.schema()).split("(", 1)[0]
    except RuntimeError:
        return False
    overload = name.partition(".")[2]
    return overload == "out" or overload.endswith("_out")


def _escaping(outputs: list, reads: list, outs: list, fresh: list) -> set:
    """The values (``unique()`` numbers) that the graph's ``outputs`` may be or alias: from each, back through
    every node whose result is not ``fresh`` (views, in-place and ``out=`` operators, lists, ``to``) to its inputs.
    ``reads[i]``, ``outs[i]``: node i's input numbers and output values."""
    made_by = {o.unique(): i for i, os in enumerate(outs) for o in os}
    escaping: set = set()
    todo = list(outputs)
    while todo:
        u = todo.pop()
        if u not in escaping:
            escaping.add(u)
            i = made_by.get(u)
            if i is not None and not fresh[i]:
                todo.extend(reads[i])
    return escaping


def _last_reads(starts: list, reads: list, outs: list, fresh: list) -> list:
    """For the results of nodes ``starts``, the last node that reads each, directly or through any value that
    may be a view of it (the result of a node that is not ``fresh`` aliases all its inputs)."""
    index = {outs[i][0].unique(): k for k, i in enumerate(starts)}
    ends = list(starts)
    roots: dict = {}  # value -> the results it may be a view of
    for i in range(len(reads)):
        read = set()
        for u in reads[i]:
            read |= roots.get(u, set())
        for k in read:
            ends[k] = i
        for o in outs[i]:
            u = o.unique()
            if u in index:
                roots[u] = {index[u]}
            elif read and not fresh[i]:
                roots[u] = read
    return ends


def buffered(graph, max_bytes: int = BUFFER_MAX_BYTES):
    """A copy of the :func:`record`-ed ``graph`` (of a cycle on the CPU) whose intermediates of at most
    ``max_bytes`` are written into one preallocated arena: ``(function, operators converted, arena)``, or
    ``(None, 0, None)`` where there is nothing to convert.

    Each :data:`_FRESH` operator whose result does not reach the graph's outputs (through views, in-place and
    ``out=`` operators, lists, anything not known to give a new tensor) calls
    its ``out=`` overload, writing into a slice of the arena with the result's recorded sizes and strides;
    ``empty`` becomes the slice itself. Slices are reused once every value that may alias them has been read
    (:func:`_plan`), so the arena stays a few times smaller than the intermediates. The kernels and their
    arguments' layouts are those of the recording, so the numbers are the same (:func:`traced_advance`
    checks them as it checks the recording); what is saved is allocating and freeing each result. An arena
    belongs to one graph, which is why a graph must not be replayed by two threads at once (a rollout's is not).
    """
    g = graph.copy()
    nodes = list(g.nodes())  # a trace has no blocks: one straight line of nodes
    kinds = [n.kind() for n in nodes]  # (inputsAt and outputsAt: list(node.inputs()) costs about 10 us a node)
    reads = [[n.inputsAt(j).unique() for j in range(n.inputsSize())] for n in nodes]
    outs = [[n.outputsAt(j) for j in range(n.outputsSize())] for n in nodes]
    # a new tensor: a _FRESH operator, not already its out= overload (whose result is its out argument)
    fresh = [k in _FRESH and not _out_overload(n) for k, n in zip(kinds, nodes)]
    escaping = _escaping([v.unique() for v in g.outputs()], reads, outs, fresh)
    picked, sizes = [], []  # (node index, output type), its buffer's bytes
    for i, n in enumerate(nodes):
        if not (fresh[i] or kinds[i] in _EMPTY) or len(outs[i]) != 1 or outs[i][0].unique() in escaping:
            continue
        ty = outs[i][0].type()
        if not isinstance(ty, torch._C.TensorType):
            continue
        shape, strides, dtype = ty.sizes(), ty.strides(), ty.dtype()  # (not ty.device(): it leaks in torch 2.13)
        if shape is None or strides is None or dtype is None or None in shape or None in strides:
            continue
        nbytes = 0 if 0 in shape else (1 + sum((a - 1) * b for a, b in zip(shape, strides))) * dtype.itemsize
        if nbytes <= max_bytes:
            picked.append((i, ty))
            sizes.append(-(-max(1, nbytes) // _ALIGN) * _ALIGN)
    if not picked:
        return None, 0, None
    starts = [i for i, _ in picked]
    offsets, top = _plan(sizes, starts, _last_reads(starts, reads, outs, fresh))
    arena = torch.empty(top, dtype=torch.uint8).untyped_storage()
    converted = 0
    for (i, ty), off in zip(picked, offsets):
        n, dtype = nodes[i], ty.dtype()
        buf = torch.empty(0, dtype=dtype).set_(arena, off // dtype.itemsize, ty.sizes(), ty.strides())
        with g.insert_point_guard(n):
            const = g.insertConstant(buf)
        if kinds[i] in _EMPTY:  # the allocation is the buffer
            outs[i][0].replaceAllUsesWith(const)
            n.destroy()
        else:  # the operator with its out= argument (the node then resolves to its out= overload)
            n.addInput(const)
            if not _out_overload(n):
                n.removeInput(n.inputsSize() - 1)
                const.node().destroy()
                continue
        converted += 1
    return torch._C._create_function_from_graph("buffered_cycle", g), converted, arena


def play(graph, args: tuple):
    """A :func:`record`-ed graph on ``args``, with the executor's graph optimisations off."""
    with torch.jit.optimized_execution(False):
        return graph(*args)


def _replays(graph, args: tuple, expected: tuple, arena=None) -> bool:
    """Whether ``graph`` gives ``expected`` on ``args``, none of its results in ``arena`` (where given)."""
    out = play(graph, args)
    return _equal(out, expected) and (arena is None or all(x.untyped_storage().data_ptr() != arena.data_ptr()
                                                           for x in out))


def _checked(graph, args: tuple, expected: tuple):
    """The recording to replay, and how many of its operators write into an arena: :func:`buffered`'s copy where
    it :func:`_replays` ``expected`` twice, else ``graph`` where it gives ``expected``, else None."""
    if BUFFERS and all(x.device.type == "cpu" for x in args):
        try:
            fast, converted, arena = buffered(graph.graph)
            if fast is not None and all(_replays(fast, args, expected, arena) for _ in range(2)):
                return fast, converted
        except Exception:  # noqa: BLE001 - an operator the conversion does not know: the plain graph
            pass
    return (graph if _replays(graph, args, expected) else None), 0


def traced_advance(advance: Callable, kin: Kinematics, consts) -> Callable | None:
    """``advance(kin, step, consts)`` recorded at the rollout's first kinematics ``kin``.

    Returns a callable ``(kin, step) -> (dq, checks, new)``, or None (the caller runs the eager
    cycle) when ``TRIC_TRACE=0``, for rollouts of fewer than :data:`MIN_STEPS` cycles, when
    recording fails, or when the replay differs from the eager cycle it was recorded from.
    """
    if not enabled() or consts.cfg.steps < MIN_STEPS:
        return None
    kind = None if kin.clearance is None else kin.clearance.kind
    full = _flat(kin)
    pattern_in = tuple(None if x is None else x.shape for x in full)  # the fields present, and their shapes
    args = tuple(x for x in full if x is not None)
    seen: dict = {}

    def cycle(*xs):
        it = iter(xs)
        with guarded() as guards:
            dq, checks, new = advance(_kinematics([None if p is None else next(it) for p in pattern_in], kind), 0,
                                      consts)
        seen["pattern"] = tuple(x is not None for x in _flat(new))
        seen["checks"] = type(checks)
        seen["eager"] = _outputs(dq, checks, new)
        seen["guards"] = tuple(guards)
        return seen["eager"] + seen["guards"]

    try:
        graph = record(cycle, args)
        graph, converted = _checked(graph, args, seen["eager"] + seen["guards"])
    except Exception as exc:  # noqa: BLE001 - any failure to record means: run the eager cycle
        warnings.warn(f"control cycle not traced ({type(exc).__name__}: {exc}); running it eagerly", RuntimeWarning)
        return None
    if graph is None:
        warnings.warn("control cycle not traced: its replay differs from the eager cycle; running it eagerly",
                      RuntimeWarning)
        return None
    eager, guards = seen["eager"], seen["guards"]
    # a guard True at the recording's own kinematics: its results took the cheap side, so cycle 0 is run eagerly too
    first = None if any(bool(g) for g in guards) else eager
    return _Traced(graph, pattern_in, seen["pattern"], kind, seen["checks"], first,
                   lambda k, step: advance(k, step, consts), len(guards), converted)
