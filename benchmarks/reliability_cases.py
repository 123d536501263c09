"""The hostile inputs of issue #17 through the real entry points; prints the reliability table.

    python benchmarks/reliability_cases.py [--jobs 2]

Each case runs ``train.py`` / ``evaluate.py`` / ``python -m tric.reports.report`` (or, for the Python
API case, a short ``python -c``) in a scratch folder beside an earlier run directory, and
records the exit code, the number of stderr lines, whether a traceback appeared and the message.
At the end the earlier run directory is compared byte for byte. Results go to
``results/discussion/reliability.md`` by hand (the table this prints).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import os
import subprocess
import sys
import tempfile
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ONE = "scenes:\n  - name: a\n    target: {shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}\n"
FAST = ["control.steps=5", "eval.pictures=false", "logger.tensorboard=false"]


def make_inputs(d: Path) -> dict:
    """Write the hostile files; returns their paths by name."""
    sys.path.insert(0, str(ROOT))
    import torch

    from tric.core.robot import default_urdf_path

    urdf = default_urdf_path().read_text()
    i = urdf.index('type="revolute"')
    j = urdf.index("<origin ", i)
    a = urdf.index('xyz="', j) + 5
    p = {}
    p["nan_origin"] = d / "nan_origin.urdf"
    p["nan_origin"].write_text(urdf[:a] + "0 nan 0" + urdf[urdf.index('"', a):])
    lo = urdf.index('lower="', i) + 7
    p["nan_limit"] = d / "nan_limit.urdf"
    p["nan_limit"].write_text(urdf[:lo] + "nan" + urdf[urdf.index('"', lo):])
    c = urdf.index('radius="', urdf.index("<collision>")) + 8
    p["neg_radius"] = d / "neg_radius.urdf"
    p["neg_radius"].write_text(urdf[:c] + "-0.02" + urdf[urdf.index('"', c):])
    p["binary_scene"] = d / "binary.yaml"
    p["binary_scene"].write_bytes(bytes(range(256)) * 8)
    p["huge_radius"] = d / "huge.yaml"
    p["huge_radius"].write_text(ONE.replace("0.05", "1.0e+300"))
    p["far_target"] = d / "far.yaml"
    p["far_target"].write_text(ONE.replace("0.5, 0.0, 0.3", "100.0, 0.0, 0.3"))
    p["base_target"] = d / "base.yaml"
    p["base_target"].write_text(ONE.replace("0.5, 0.0, 0.3", "0.0, 0.0, 0.1"))
    obst = "{shape: box, size: [0.01, 0.01, 0.01], position: [0.2, 0.3, 0.1]}"
    lines = ["o0: &o0 [" + ", ".join([obst] * 10) + "]"]
    lines += [f"o{k}: &o{k} [" + ", ".join([f"*o{k - 1}"] * 10) + "]" for k in range(1, 6)]
    lines.append("scenes:\n  - name: a\n    target: {shape: sphere, radius: 0.05, position: [0.5, 0, 0.3]}\n    obstacles: *o5")
    p["alias_bomb"] = d / "bomb.yaml"
    p["alias_bomb"].write_text("\n".join(lines))
    p["many_scenes"] = d / "many.yaml"
    with open(p["many_scenes"], "w") as f:
        f.write("scenes:\n")
        for k in range(200_000):
            f.write(f"  - name: s{k}\n    target: {{shape: sphere, radius: 0.05, position: [0.5, 0.0, 0.3]}}\n")
    # demonstrations
    from tric.runs.dataset import save_demonstrations
    from tric.core.robot import Robot
    from tric.core.scenes import parse_scenes
    import yaml

    robot = Robot.load()
    good = d / "good.npz"
    q = torch.zeros(1, 4, 14, dtype=torch.float64).clamp(robot.lower, robot.upper)
    save_demonstrations(good, q, torch.tensor([3]), parse_scenes(yaml.safe_load(ONE)))
    p["truncated_npz"] = d / "truncated.npz"
    p["truncated_npz"].write_bytes(good.read_bytes()[:300])
    p["hidden_npz"] = d / "hidden.npz"  # the good members plus a 2 GiB array of zeros, deflated
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(p["hidden_npz"], "w", zipfile.ZIP_DEFLATED, compresslevel=1) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info))
        with dst.open("extra.npy", "w", force_zip64=True) as f:
            hdr = io.BytesIO()
            np.lib.format.write_array_header_2_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (2**28,)})
            f.write(hdr.getvalue())
            chunk = bytes(2**26)
            for _ in range(32):
                f.write(chunk)
    p["hidden_q_npz"] = d / "hidden_q.npz"  # q itself 2 GiB (a lie about nothing: a real big array)
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(p["hidden_q_npz"], "w", zipfile.ZIP_DEFLATED, compresslevel=1) as dst:
        for info in src.infolist():
            if info.filename != "q.npy":
                dst.writestr(info.filename, src.read(info))
        with dst.open("q.npy", "w", force_zip64=True) as f:
            hdr = io.BytesIO()
            np.lib.format.write_array_header_2_0(hdr, {"descr": "<f8", "fortran_order": False, "shape": (1, 2**28 // 14, 14)})
            f.write(hdr.getvalue())
            for _ in range(32):
                f.write(bytes(2**26))
    # checkpoints
    from tric.runs.checkpoint import save_checkpoint
    from tric.methods.tric.cost import Cost
    from tric.core.features import FeaturePreprocessor, TaskFeatures

    tf = TaskFeatures(robot)
    g = torch.Generator().manual_seed(8)
    qs = robot.lower + (robot.upper - robot.lower) * torch.rand(30, 14, generator=g, dtype=torch.float64)
    obj = torch.eye(4, dtype=torch.float64).expand(30, 4, 4).clone()
    obj[:, :3, 3] = torch.tensor([0.5, 0.0, 0.3], dtype=torch.float64)
    pre = FeaturePreprocessor.fit(tf(qs, obj), tf.names)
    ck = d / "good.pt"
    save_checkpoint(ck, "tric", {"K": 3, "D": pre.dim, "delta1": 1e3, "delta2": 0.03}, Cost(pre.dim, 3, seed=1).state_dict(),
                    pre, robot, "")
    base = torch.load(ck, weights_only=True)
    for name, change in [("ck_no_robot", lambda c: c.pop("robot")),
                         ("ck_no_raw_names", lambda c: c["preprocessing"].pop("raw_names")),
                         ("ck_nan", lambda c: next(iter(c["state_dict"].values())).fill_(float("nan")))]:
        import copy

        c = copy.deepcopy(base)
        change(c)
        p[name] = d / f"{name}.pt"
        torch.save(c, p[name])
    p["ck_random"] = d / "random.pt"
    p["ck_random"].write_bytes(os.urandom(4096))
    p["ck_good"] = ck
    p["one"] = d / "one.yaml"
    p["one"].write_text(ONE)
    return p


def cases(p: dict, runs: Path) -> list:
    ev = ["method=teacher", f"eval.scenes_file={p['one']}"] + FAST
    return [
        ("URDF: NaN in a joint <origin>", "evaluate.py", ev + [f"robot.urdf={p['nan_origin']}"]),
        ("URDF: NaN joint limit", "evaluate.py", ev + [f"robot.urdf={p['nan_limit']}"]),
        ("URDF: negative collision radius", "evaluate.py", ev + [f"robot.urdf={p['neg_radius']}"]),
        ("scene file: binary", "evaluate.py", ["method=teacher", f"eval.scenes_file={p['binary_scene']}"] + FAST),
        ("scene file: radius 1e300", "evaluate.py", ["method=teacher", f"eval.scenes_file={p['huge_radius']}"] + FAST),
        ("scene file: target at x = 100 m", "evaluate.py", ["method=teacher", f"eval.scenes_file={p['far_target']}"] + FAST),
        ("scene file: target inside the arm's base", "evaluate.py",
         ["method=teacher", f"eval.scenes_file={p['base_target']}"] + FAST),
        ("scene file: YAML aliases, 100,000 obstacles", "evaluate.py",
         ["method=teacher", f"eval.scenes_file={p['alias_bomb']}"] + FAST),
        ("scene file: 200,000 scenes (20 MB)", "evaluate.py",
         ["method=teacher", f"eval.scenes_file={p['many_scenes']}"] + FAST),
        (".npz: truncated", "train.py", [f"data.demonstrations={p['truncated_npz']}"] + FAST),
        (".npz: hides an extra 2 GiB array", "train.py", [f"data.demonstrations={p['hidden_npz']}"] + FAST),
        (".npz: q of 2 GiB, 2 MB on disk", "train.py", [f"data.demonstrations={p['hidden_q_npz']}"] + FAST),
        ("checkpoint: no robot entry", "evaluate.py", [f"checkpoint={p['ck_no_robot']}", f"eval.scenes_file={p['one']}"] + FAST),
        ("checkpoint: no preprocessing.raw_names", "evaluate.py",
         [f"checkpoint={p['ck_no_raw_names']}", f"eval.scenes_file={p['one']}"] + FAST),
        ("checkpoint: NaN weights", "evaluate.py", [f"checkpoint={p['ck_nan']}", f"eval.scenes_file={p['one']}"] + FAST),
        ("checkpoint: random bytes (no unsafe advice)", "evaluate.py",
         [f"checkpoint={p['ck_random']}", f"eval.scenes_file={p['one']}"] + FAST),
        ("evaluate.py method=teacher checkpoint=X", "evaluate.py", ["method=teacher", f"checkpoint={p['ck_good']}"]),
        *[(f"override {o}", "train.py", [o]) for o in
          ["seed=abc", "model.K=abc", "model.K=1.5", "loss.alpha_n=-1", "loss.alpha_g=abc", "control.steps=0",
           "control.steps=abc", "train.iterations=0", "data.sigma=-1", "data.N=5", "+foo=1", "+train.bogus=1",
           "+eval.bogus=1", "foo=1", "model=nope", "model.K=(("]],
        ("python -m tric.reports.report /nonexistent", "-m tric.reports.report", [str(runs.parent / "nonexistent")]),
        ("API: FeaturePreprocessor.fit on 5 equal postures", "-c", [
            "import torch\nfrom tric.core.robot import Robot\nfrom tric.core.features import TaskFeatures, FeaturePreprocessor\n"
            "r = Robot.load(); tf = TaskFeatures(r); o = torch.eye(4, dtype=torch.float64); o[:3, 3] = torch.tensor([0.5, 0, 0.3])\n"
            "FeaturePreprocessor.fit(tf(torch.zeros(5, 14, dtype=torch.float64), o), tf.names)"]),
    ]


def run_case(case, tmp: Path, runs: Path, k: int):
    name, script, args = case
    if script == "-m tric.reports.report":
        cmd = [sys.executable, "-m", "tric.reports.report", *args]
    elif script == "-c":
        cmd = [sys.executable, "-c", *args]
    else:
        cmd = [sys.executable, str(ROOT / script), *args, f"hydra.run.dir=${{unique_dir:{runs / f'case{k:02d}'}}}"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    env.pop("TRIC_DEBUG", None)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=600)
    dt = time.perf_counter() - t0
    lines = r.stderr.strip().splitlines()
    failed = (runs / f"case{k:02d}" / "FAILED").is_file()
    return name, r.returncode, len(lines), "Traceback" in r.stderr + r.stdout, (lines[-1] if lines else ""), dt, failed


def digest(folder: Path) -> dict:
    return {str(f): hashlib.sha256(f.read_bytes()).hexdigest() for f in folder.rglob("*") if f.is_file()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        p = make_inputs(tmp)
        runs = tmp / "outputs"
        earlier = runs / "earlier"
        r = subprocess.run([sys.executable, str(ROOT / "evaluate.py"), "method=teacher", f"eval.scenes_file={p['one']}",
                            *FAST, f"hydra.run.dir={earlier}"], cwd=tmp, env=dict(os.environ, OMP_NUM_THREADS="1"),
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        before = digest(earlier)
        cs = cases(p, runs)
        with ThreadPoolExecutor(args.jobs) as ex:
            rows = list(ex.map(lambda kc: run_case(kc[1], tmp, runs, kc[0]), enumerate(cs)))
        intact = digest(earlier) == before
        temps = [str(f) for f in tmp.rglob("*") if ".tric-tmp." in f.name]
    print("| case | exit | stderr lines | traceback | FAILED marker | message | s |")
    print("|---|---|---|---|---|---|---|")
    for name, rc, n, tb, msg, dt, failed in rows:
        msg = msg.replace(str(tmp), "TMP").replace("|", "\\|")
        if len(msg) > 160:
            msg = msg[:157] + "..."
        print(f"| {name} | {rc} | {n} | {'yes' if tb else 'no'} | {'yes' if failed else '-'} | {msg} | {dt:.1f} |")
    refused = sum(1 for r in rows if r[1] == 2 and r[2] == 1 and not r[3])
    print(f"\n{len(rows)} cases: {refused} refused with one line and exit code 2, "
          f"{sum(1 for r in rows if r[3])} tracebacks, {sum(1 for r in rows if r[1] not in (0, 2))} other exit codes; "
          f"earlier run directory byte-identical: {intact}; temporary files left: {len(temps)}")


if __name__ == "__main__":
    main()
