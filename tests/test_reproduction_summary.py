"""benchmarks/reproduction_summary.py on a made-up reproduction folder: job and fit seconds, the spans after the
fits from the jobs' logs, and which jobs have another folder's summaries."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "reproduction_summary.py"


def _job(folder: Path, seconds: float, training: dict | None, summary: dict, log: list | None = None) -> None:
    folder.mkdir(parents=True)
    r = {"summary": summary, "seconds": seconds}
    if training is not None:
        r["training"] = training
    (folder / "results.json").write_text(json.dumps(r))
    if log is not None:
        (folder / "train.log").write_text("\n".join(log) + "\n")


def _line(clock: str, text: str) -> str:
    return f"[2026-12-25 {clock}][tric.runs.jobs][INFO] - {text}"


def _out(tmp: Path, name: str, grasp: float) -> Path:
    out = tmp / name
    _job(out / "sweep" / "0_K=0", 10.0, {"seconds": 6.0, "from_cache": False}, {"grasp_error_mean": grasp},
         [_line("12:00:00,000", "run directory: x"), _line("12:00:06,000", "evaluating on 15 scenes"),
          "validation_00   0.05  True", _line("12:00:09,500", "run directory: x")])
    _job(out / "sweep" / "1_K=30", 4.0, {"seconds": 3.0, "from_cache": True}, {"grasp_error_mean": 0.5},
         [_line("12:01:00,000", "trained model from the fit cache: y"), _line("12:01:00,250", "evaluating on 2 scenes"),
          _line("12:01:01,000", "run directory: x")])
    _job(out / "teacher_validation", 2.0, None, {"grasp_error_mean": 0.1, "seconds": 2.0})
    return out


def _run(*args) -> str:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                          check=True).stdout


def test_reproduction_summary_sums_and_compares(tmp_path):
    a, b = _out(tmp_path, "a", 0.05), _out(tmp_path, "b", 0.06)
    out = _run(a, "--cores", "2").splitlines()
    assert out[0] == f"3 jobs under {a}: their own seconds sum to 16 s; 1 fits not from the cache take 6 s of it"
    assert out[1] == '2 training jobs: from "evaluating on" to the end of their logs 4.2 s'  # 3.5 + 0.75
    assert out[2] == "on 2 core(s), one job per core, at these jobs' speed: at least 8 s of wall, of which the fits alone 3 s"
    assert _run(a, "--cores", "3").splitlines()[2].endswith("at least 5 s of wall, of which the fits alone 2 s")
    assert _run(a, "--sweeps", "teacher").splitlines()[1] == \
        '0 training jobs: from "evaluating on" to the end of their logs 0.0 s'
    cmp = _run(a, "--against", b).splitlines()
    assert cmp[3] == f"2 of 3 jobs have the same summary as under {b}; the others:" and cmp[4:] == ["  sweep/0_K=0"]
