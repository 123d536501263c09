"""Speed of kinematics: FK + Eq. (18) features, feature Jacobians, one configuration.

    python benchmarks/bench_kinematics.py [--runs 5] [--threads 2] [--json out.json] [--cold-cache] [--chunks N ...]

Each row is the median wall-clock time of ``--runs`` runs (after one warm-up call, which for
the compiled rows is the compilation and is reported separately), with the CPU time of the
process beside it. Targets (the kinematics issue):

* FK + 224 features for 64,800 configurations (27 x 40 x 60 noisy samples, one object pose
  per configuration)                                                  target <= 0.25 s
* features + Jacobians (224 x 14) for 1,080 configurations (27 x 40)   target <= 0.15 s
* one configuration: FK + features + Jacobian                         target <= 2 ms

The reference, measured in the same run, is pinocchio (PyPI ``pin``) on the same URDF, called
from a Python loop over configurations on one core (pinocchio has no batched FK):
``forwardKinematics`` + ``updateFramePlacements`` for the feature rows (FK only: pinocchio
computes no features), plus ``computeJointJacobians`` and the 7 landmark frame Jacobians for the
Jacobian rows. tric and pinocchio alternate within each run; ``pin/tric`` is the median over
runs of the pinocchio time over the tric time: above 1, tric is faster.

``--json OUT`` writes, besides every row, the top-level ``features_per_s`` (FK + 224 features on
the default path, ``features_batched()`` without opting in: eager, :class:`tric.core.treefk.TreeFK`,
float32 as the data set uses it) and ``pin_fk_per_s`` (pinocchio's FK-only throughput in the same
rows), their ratio ``features_over_pin_fk``, and the same for float64.

``--chunks N ...`` adds a row per chunk size of the default path (float32), each checked to give
the default chunk's features to the last bit (the chunk is a speed setting, ``EAGER_CHUNK``).

``--cold-cache`` points inductor at an empty cache directory, so the reported compile time is
that of a first run on a fresh machine; without it, a warm cache from earlier runs is used.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time

N_FEATURES = 27 * 40 * 60
N_JACOBIAN = 27 * 40
TARGETS = {"features": 0.25, "jacobian": 0.15, "single": 0.002}
LANDMARKS = ("tip_1", "tip_2", "tip_3", "digit_1", "digit_2", "digit_3", "palm_center")


def timed(fns, runs: int, inner: int = 1):
    """Wall and CPU seconds per call of each of ``fns``, interleaved: run r times every fn in turn
    (so a change in machine load hits all alike), ``inner`` calls per timing."""
    wall = [[] for _ in fns]
    cpu = [[] for _ in fns]
    for _ in range(runs):
        for k, fn in enumerate(fns):
            w, c = time.perf_counter(), time.process_time()
            for _ in range(inner):
                fn()
            wall[k].append((time.perf_counter() - w) / inner)
            cpu[k].append((time.process_time() - c) / inner)
    return wall, cpu


def inputs(robot, n, seed=0):
    """``n`` configurations uniform in the joint limits, 27 object poses on the table, repeated."""
    import torch

    g = torch.Generator().manual_seed(seed)
    q = robot.lower + (robot.upper - robot.lower) * torch.rand(n, robot.dof, generator=g, dtype=torch.float64)
    obj = torch.eye(4, dtype=torch.float64).repeat(27, 1, 1)
    ang = 2 * torch.pi * torch.rand(27, generator=g, dtype=torch.float64)
    obj[:, 0, 0], obj[:, 0, 1], obj[:, 1, 0], obj[:, 1, 1] = ang.cos(), -ang.sin(), ang.sin(), ang.cos()
    obj[:, :3, 3] = torch.stack([0.3 + 0.4 * torch.rand(27, generator=g, dtype=torch.float64),
                                 -0.4 + 0.8 * torch.rand(27, generator=g, dtype=torch.float64),
                                 torch.full((27,), 0.05, dtype=torch.float64)], 1)
    return q, obj.repeat_interleave((n + 26) // 27, 0)[:n].contiguous()


class Pinocchio:
    """pinocchio on the same URDF; ``<mimic>`` handled natively if it can, else by expanding q."""

    def __init__(self, robot):
        import numpy as np
        import pinocchio as pin

        self.pin, self.np = pin, np
        path = str(robot.path)
        self.mimic = "native"
        try:
            model = pin.buildModelFromUrdf(path, mimic=True)
            names, self.expand = robot.joint_names, False
            if model.nq != robot.dof:
                raise ValueError(f"nq = {model.nq}")
        except (ValueError, RuntimeError, TypeError) as exc:  # pin 4.1: knuckle after its mimic in the tree
            self.mimic = f"independent joint, q expanded by tric's coupling (mimic=True failed: {exc})"
            model = pin.buildModelFromUrdf(path)
            names, self.expand = robot.chain_joint_names, True
        self.model, self.data = model, model.createData()
        self.cols = [model.idx_qs[model.getJointId(n)] for n in names]
        self.frames = [model.getFrameId(f) for f in LANDMARKS]
        self.robot = robot

    def q(self, q):
        """(B, 14) torch float64 -> (B, nq) numpy in pinocchio's joint order."""
        th = self.robot.expand(q) if self.expand else q
        out = self.np.zeros((q.shape[0], self.model.nq))
        out[:, self.cols] = th.numpy()
        return out

    def fk(self, Q):
        pin, m, d = self.pin, self.model, self.data
        for qq in Q:
            pin.forwardKinematics(m, d, qq)
            pin.updateFramePlacements(m, d)

    def fk_jacobians(self, Q):
        pin, m, d = self.pin, self.model, self.data
        ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for qq in Q:
            pin.computeJointJacobians(m, d, qq)  # includes forwardKinematics
            pin.updateFramePlacements(m, d)
            for f in self.frames:
                pin.getFrameJacobian(m, d, f, ref)

    def check(self, q):
        """Largest difference of landmark poses against tric's FK (same robot?)."""
        Q = self.q(q)
        T = self.robot.link_poses(q, list(LANDMARKS)).numpy()
        err = 0.0
        for i, qq in enumerate(Q):
            self.pin.forwardKinematics(self.model, self.data, qq)
            self.pin.updateFramePlacements(self.model, self.data)
            for k, f in enumerate(self.frames):
                err = max(err, float(abs(self.data.oMf[f].homogeneous - T[i, k]).max()))
        return err


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--cold-cache", action="store_true", help="empty inductor cache: first-run compile time")
    ap.add_argument("--no-compile", action="store_true", help="skip the compiled rows")
    ap.add_argument("--chunks", type=int, nargs="+", default=(), metavar="N",
                    help="also time the default path (float32) with these chunk sizes")
    args = ap.parse_args()
    os.environ.pop("TRIC_COMPILE", None)  # the default rows measure what a user gets without opting in
    if args.cold_cache:
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="tric-inductor-")

    import torch

    torch.set_num_threads(args.threads)
    import tric.core.features as features
    from tric.core.features import COMPILED_CHUNK, EAGER_CHUNK, TaskFeatures
    from tric.core.robot import Robot

    robot = Robot.load()
    tf = TaskFeatures(robot)
    q, obj = inputs(robot, N_FEATURES)
    try:
        pin = Pinocchio(robot)
    except ImportError:
        pin = None  # no reference: pip install pin (or the project's [bench] extra)
    pin_err = pin.check(q[:50]) if pin else None
    Qf, Qj = (pin.q(q), pin.q(q[:N_JACOBIAN])) if pin else (None, None)
    load0 = os.getloadavg()
    rows = []

    def row(task, dtype, mode, n, target_key, fn, pin_fn, inner=1, first=None):
        fn()  # warm-up (compiles where compiled)
        if pin is None:
            (w,), (c,) = timed([fn], args.runs, inner)
            pw = [float("nan")] * len(w)
        else:
            (w, pw), (c, _) = timed([fn, pin_fn], args.runs, inner)
        s, p = statistics.median(w), statistics.median(pw)
        target = TARGETS[target_key]
        rows.append({"task": task, "dtype": str(dtype).replace("torch.", ""), "mode": mode, "n": n,
                     "median_s": s, "cpu_s": statistics.median(c), "runs_s": w, "per_s": n / s,
                     "target_s": target, "pass": s <= target, "pin_s": p, "pin_runs_s": pw,
                     "pin_over_tric": statistics.median([a / b for a, b in zip(pw, w)]), "first_call_s": first})

    with torch.inference_mode():
        for dtype in (torch.float32, torch.float64):
            qd, od = q.to(dtype), obj.to(dtype)
            modes = [("default (eager, TreeFK)", None)] + ([] if args.no_compile else [("compiled", True)])
            for mode, comp in modes:
                t0 = time.perf_counter()
                tf.features_batched(qd, od, compile=comp)
                first = time.perf_counter() - t0
                row("FK + 224 features", dtype, f"{mode}, chunks of {COMPILED_CHUNK if comp else EAGER_CHUNK}", N_FEATURES,
                    "features", lambda: tf.features_batched(qd, od, compile=comp), lambda: pin.fk(Qf), first=first)
        qd, od = q.to(torch.float32), obj.to(torch.float32)
        ref = tf.features_batched(qd, od) if args.chunks else None
        for n in args.chunks:  # a speed setting only: the same bits for every chunk
            if not torch.equal(tf.features_batched(qd, od, chunk=n), ref):
                raise SystemExit(f"chunks of {n} change the features: the chunk is not a speed setting")
            row("FK + 224 features", torch.float32, f"eager, TreeFK, chunks of {n} (--chunks)", N_FEATURES,
                "features", lambda n=n: tf.features_batched(qd, od, chunk=n), lambda: pin.fk(Qf))
        for dtype in (torch.float32, torch.float64):
            qd, od = q[:N_JACOBIAN].to(dtype), obj[:N_JACOBIAN].to(dtype)
            row("features + Jacobians", dtype, "eager", N_JACOBIAN, "jacobian",
                lambda: tf.features_and_jacobian(qd, od), lambda: pin.fk_jacobians(Qj))
        for dtype in (torch.float64, torch.float32):
            q1, o1 = q[:1].to(dtype), obj[0].to(dtype)
            row("one config: FK + features + Jacobian", dtype, "eager", 1, "single",
                lambda: tf.features_and_jacobian(q1, o1), lambda: pin.fk_jacobians(Qj[:1]), inner=200)
    load1 = os.getloadavg()

    # compiled vs eager: does compilation pay, and after how many calls of 64,800?
    pays = {}
    for dt in ("float32", "float64"):
        e = [r for r in rows if r["dtype"] == dt and r["task"] == "FK + 224 features" and r["mode"].startswith("default")]
        c = [r for r in rows if r["dtype"] == dt and r["task"] == "FK + 224 features" and r["mode"].startswith("comp")]
        if e and c:
            compile_s = c[0]["first_call_s"] - c[0]["median_s"]
            gain = e[0]["median_s"] - c[0]["median_s"]
            pays[dt] = {"compile_s": compile_s, "gain_per_call_s": gain,
                        "break_even_calls": compile_s / gain if gain > 0 else float("inf")}

    info = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
            "torch": torch.__version__, "pinocchio": pin.pin.__version__ if pin else None, "threads": args.threads,
            "runs": args.runs, "cold_cache": args.cold_cache, "loadavg_before": load0, "loadavg_after": load1,
            "pinocchio_mimic": pin.mimic if pin else None, "pinocchio_vs_tric_fk_max_abs_diff": pin_err,
            "compile_error": features._COMPILED_FEATURES.error}
    print(f"torch {info['torch']}, pinocchio {info['pinocchio']}, {args.threads} threads, "
          f"median of {args.runs}; load average {load0[0]:.2f} before, {load1[0]:.2f} after")
    if pin:
        print(f"pinocchio: <mimic> as {pin.mimic}; landmark poses agree with tric to {pin_err:.1e}")
    else:
        print("pinocchio is not installed (pip install pin): no reference columns")
    hdr = f"{'task':38s} {'dtype':8s} {'mode':42s} {'n':>6s} {'median s':>10s} {'cpu s':>9s} {'per s':>10s} " \
          f"{'target s':>9s} {'':4s} {'pin s':>9s} {'pin/tric':>8s}"
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['task']:38s} {r['dtype']:8s} {r['mode']:42s} {r['n']:6d} {r['median_s']:10.4g} {r['cpu_s']:9.4g} "
              f"{r['per_s']:10.4g} {r['target_s']:9.4g} {'pass' if r['pass'] else 'FAIL':4s} {r['pin_s']:9.4g} "
              f"{r['pin_over_tric']:8.2f}")
    for dt, p in pays.items():
        print(f"compile ({dt}, first call minus a compiled call): {p['compile_s']:.1f} s; saves "
              f"{p['gain_per_call_s']:.3f} s per 64,800-call: pays after {p['break_even_calls']:.0f} calls")
    if info["compile_error"]:
        print(f"torch.compile failed, compiled rows ran eagerly: {info['compile_error']}")
    # the machine-readable numbers: the default path (what features_batched() does without
    # opting in: eager, TreeFK) against pinocchio's FK-only throughput, measured alternating in this run
    default = {dt: next((r for r in rows if r["task"] == "FK + 224 features" and r["dtype"] == dt
                         and r["mode"].startswith("default")), None) for dt in ("float32", "float64")}
    summary = {}
    if default["float32"] is not None:
        d32, d64 = default["float32"], default["float64"]
        summary = {"features_per_s": d32["per_s"], "features_dtype": "float32 (the data set's dtype)",
                   "pin_fk_per_s": N_FEATURES / d32["pin_s"] if pin else None,
                   "features_over_pin_fk": d32["pin_over_tric"] if pin else None,
                   "features_per_s_float64": d64["per_s"] if d64 else None,
                   "pin_fk_per_s_float64_row": N_FEATURES / d64["pin_s"] if (pin and d64) else None,
                   "features_over_pin_fk_float64": d64["pin_over_tric"] if (pin and d64) else None,
                   "threads": args.threads}
        print(f"default path: {summary['features_per_s']:.4g} configs/s (float32); pinocchio FK "
              f"{summary['pin_fk_per_s'] or float('nan'):.4g} configs/s; ratio {summary['features_over_pin_fk'] or float('nan'):.2f}"
              f" (float64: {summary['features_over_pin_fk_float64'] or float('nan'):.2f})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**summary, "info": info, "rows": rows, "compile": pays}, f, indent=1)


if __name__ == "__main__":
    main()
