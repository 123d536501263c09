"""tric.runs.guard.run_app's fast exit: the exit code, the atexit handlers, the log file and the output are kept."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# A stand-in for a Hydra main: it logs to a file through a buffer, registers an atexit handler, leaves text in Python's and in the C
# library's output buffers, makes a temporary folder that only a finaliser removes, then ends as asked.
_APP = """
import atexit, ctypes, logging, logging.handlers, sys, tempfile
from pathlib import Path
from tric.runs.guard import run_app
out = Path(sys.argv[1])
how = sys.argv[2]
def main():
    log = logging.getLogger("app")
    # held in memory until logging.shutdown (an atexit handler) flushes it into the file
    handler = logging.handlers.MemoryHandler(1000, flushLevel=logging.CRITICAL, target=logging.FileHandler(out / "app.log"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.info("the last record")
    atexit.register(lambda: (out / "atexit").write_text("ran"))
    tmp = tempfile.TemporaryDirectory(dir=out)
    (out / "tmpdir").write_text(tmp.name)
    main.keep = tmp  # alive until the exit: only its finaliser removes it
    # a non-daemon thread still at work: the normal exit joins it before the atexit handlers
    import threading, time
    threading.Thread(target=lambda: (time.sleep(0.3), (out / "thread").write_text("joined"))).start()
    sys.stdout.write("python-buffered")  # no newline, not flushed
    ctypes.CDLL(None).printf(b"c-buffered")  # C stdio, not flushed
    if how == "exit2":
        sys.exit(2)
    if how == "message":
        sys.exit("a message")
    if how == "bad":
        raise ValueError("a bad override")
run_app(main)
raise SystemExit("not reached: run_app ends the process")
"""


def _run(tmp_path, how, fast="1"):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "TRIC_FAST_EXIT": fast}
    for name in ("TRIC_DEBUG", "PYTHONUNBUFFERED"):  # buffered output, as a plain shell gives it
        env.pop(name, None)
    return subprocess.run([sys.executable, "-c", _APP, str(tmp_path), how], capture_output=True, text=True, env=env,
                          cwd=ROOT, timeout=120)


@pytest.mark.parametrize("how, code", [("return", 0), ("exit2", 2), ("message", 1), ("bad", 2)])
def test_fast_exit_keeps_the_code_the_handlers_and_the_output(tmp_path, how, code):
    out = _run(tmp_path, how)
    assert out.returncode == code, out.stderr
    assert "python-buffered" in out.stdout and "c-buffered" in out.stdout
    assert (tmp_path / "atexit").read_text() == "ran"
    assert (tmp_path / "thread").read_text() == "joined"
    assert "the last record" in (tmp_path / "app.log").read_text()
    assert not Path((tmp_path / "tmpdir").read_text()).exists()  # the finaliser ran
    assert "not reached" not in out.stderr
    if how == "message":
        assert "a message" in out.stderr
    if how == "bad":
        assert "error: a bad override" in out.stderr


def test_switched_off_returns_to_the_caller(tmp_path):
    out = _run(tmp_path, "return", fast="0")
    assert out.returncode == 1 and "not reached" in out.stderr  # run_app returned; the script went on
    assert "python-buffered" in out.stdout and (tmp_path / "atexit").read_text() == "ran"


@pytest.mark.parametrize("entry", ["train_main", "evaluate_main"])
def test_console_scripts_run_through_run_app(tmp_path, entry):
    """tric-train and tric-evaluate (the wheel's commands) refuse an unknown key as the scripts do: one line, code 2."""
    code = f"import sys; sys.argv = ['tric', 'no_such_key=1']; from tric.cli import {entry}; {entry}()"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "no_such_key" in lines[0], out.stderr


_POOL = """
import sys
from tric.runs.guard import run_app
def main():
    from joblib.externals.loky import get_reusable_executor
    # the joblib launcher's pool of a sweep (-m); its idle workers would live an hour
    print(sum(get_reusable_executor(max_workers=2, timeout=3600).map(abs, [-1, -2, 3])))
run_app(main)
"""


def test_a_sweeps_worker_pool_is_stopped_not_waited_for(tmp_path):
    """The threading module's exit hooks run first, as in the normal exit: they stop the pool's workers. Without
    them multiprocessing's atexit handler waits for the idle workers' hour (the subprocess timeout fails the test),
    or the workers lose their semaphores and print tracebacks."""
    out = subprocess.run([sys.executable, "-c", _POOL], capture_output=True, text=True, cwd=tmp_path, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "TRIC_FAST_EXIT": "1"})
    assert out.returncode == 0 and out.stdout.strip() == "6", out.stderr
    assert "Traceback" not in out.stderr, out.stderr
