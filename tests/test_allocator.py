"""tric.core.allocator: freed large buffers are reused (fewer page faults), and a fit is the same bit for bit."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tric.core import allocator

ROOT = Path(__file__).resolve().parents[1]

# In a fresh process (the allocator's settings are the process's): tune or not, then allocate, touch and free
# three blocks of 16, 16 and 12 MiB 8 times, as each L-BFGS evaluation does with its temporaries, and print the
# minor page faults.
_FAULTS = """
import resource, sys, torch
from tric.core.allocator import tune
print(tune())
x = torch.ones(1)
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
before = faults()
for _ in range(8):
    a = torch.empty(2 << 20, dtype=torch.float64).fill_(1.0)  # 16 MiB
    b = torch.empty(2 << 20, dtype=torch.float64).fill_(1.0)
    c = torch.empty(3 << 19, dtype=torch.float64).fill_(1.0)  # 12 MiB
    del a, b, c
print(faults() - before)
"""

# A small fit of Eq. (11) whose temporaries ((K + 1) x S * M float64, 2.9 MB) lie between glibc's default mmap
# threshold (128 KiB) and the tuned one: the parameters, printed exactly.
_FIT = """
import torch
from tric.core.allocator import tune
tune()
torch.set_num_threads(1)
from tric.methods.tric.fit import train_cost
from tric.methods.tric.loss import Steps
g = torch.Generator().manual_seed(3)
S, M, D, n = 200, 60, 30, 14
y = torch.rand(S, D, generator=g, dtype=torch.float64)
steps = Steps(y, torch.randn(S, D, n, generator=g, dtype=torch.float64) * 0.1,
              torch.randn(S, n, generator=g, dtype=torch.float64) * 0.01,
              y.unsqueeze(1) + 0.05 * torch.randn(S, M, D, generator=g, dtype=torch.float64),
              torch.rand(S, M, generator=g, dtype=torch.float64),
              torch.zeros(S, dtype=torch.int64), torch.arange(1, S + 1))
cost, hist = train_cost(steps, 30, iterations=15, seed=1)
for p in cost.parameters():
    print(p.detach().flatten().tolist())
print(float(hist["total"][-1]).hex())
"""


def _run(code: str, malloc: str, **glibc) -> list[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}  # glibc's own settings: only ours
    env.update({allocator.ENV: malloc, "PYTHONPATH": str(ROOT)}, **glibc)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout.split("\n")


def test_switch_reads_the_environment(monkeypatch):
    monkeypatch.setenv(allocator.ENV, "0")
    assert not allocator.enabled() and allocator.tune() is False
    monkeypatch.setenv(allocator.ENV, "off")
    assert not allocator.enabled()
    monkeypatch.delenv(allocator.ENV)
    assert allocator.enabled()


@pytest.mark.skipif(allocator._glibc() is None, reason="tric.core.allocator tunes glibc only")
def test_freed_large_buffers_are_reused():
    on = _run(_FAULTS, "1")
    # untuned, at glibc's default threshold (128 KiB) held fixed: glibc raises it by itself after some frees, by how
    # much depends on what the process freed before (30,744 to 89,958 faults here), so it is pinned for the reference
    off = _run(_FAULTS, "0", MALLOC_MMAP_THRESHOLD_=str(128 << 10))
    assert on[0] == "True" and off[0] == "False"
    pages = (44 << 20) // os.sysconf("SC_PAGE_SIZE")  # one round's three blocks
    # untuned, glibc maps the blocks afresh, and their pages fault again in every round
    assert int(off[1]) >= 4 * pages, off
    # tuned, the first round's pages fault once and the next seven rounds reuse them
    assert int(on[1]) < 2.5 * pages, on


def test_fit_is_the_same_bit_for_bit():
    assert _run(_FIT, "1") == _run(_FIT, "0")
