"""dcomm.memory: glibc keeps freed memory, so freed blocks are reused instead of page-faulted back in."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from dcomm import memory

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# malloc, touch and free three 8 MiB blocks, four times; prints the page faults of each round
MALLOC_SCRIPT = """
import ctypes, json, resource
from dcomm.memory import keep_freed_memory
outcome = keep_freed_memory()
libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
size, faults = 8 << 20, []
for _ in range(4):
    blocks = [libc.malloc(size) for _ in range(3)]
    start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for b in blocks:
        ctypes.memset(b, 1, size)
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start)
    for b in blocks:
        libc.free(b)
print(json.dumps({"outcome": outcome, "faults": faults}))
"""

# 150 auto-resetting steps of 1024 envs; prints the outcome and the minor page faults per step
# over the last 100 (after the warm-up)
ENV_SCRIPT = """
import json, resource, torch
from dcomm.memory import keep_freed_memory
outcome = keep_freed_memory()
from dcomm.rl.keys import GROUP
from dcomm.tasks.gridnav.env import GridNavEnv
torch.set_num_threads(1)
env = GridNavEnv(size=10, max_steps=50, num_envs=1024, seed=0)
td = env.reset()
gen = torch.Generator().manual_seed(0)
for t in range(150):
    if t == 50:
        start = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    td.set((GROUP, "action"), torch.randint(0, 5, (1024, 2), generator=gen))
    _, td = env.step_and_maybe_reset(td)
faults = (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - start) / 100
print(json.dumps({"outcome": outcome, "faults": faults}))
"""


def _run(script: str, **env: str) -> dict:
    clean = {k: v for k, v in os.environ.items()
             if k not in ("DCOMM_KEEP_FREED_MEMORY", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")}
    out = subprocess.run([sys.executable, "-c", script], env={**clean, **env}, capture_output=True,
                         text=True, check=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt")
def test_freed_blocks_are_reused_instead_of_faulted_back_in():
    """Three 8 MiB blocks, touched and freed, four times: by default glibc trims them and every
    round page-faults all 6144 pages again; with the setting only the first round does."""
    kept, default = _run(MALLOC_SCRIPT), _run(MALLOC_SCRIPT, DCOMM_KEEP_FREED_MEMORY="0")
    assert kept["outcome"] == "set" and default["outcome"] == "off"
    pages = 3 * (8 << 20) // 4096
    assert all(f > 0.9 * pages for f in default["faults"]), default
    assert kept["faults"][0] > 0.9 * pages and max(kept["faults"][1:]) < 0.01 * pages, kept


@pytest.mark.slow  # a fresh interpreter with torch and the env; make test checks the setting and its opt-outs in-process
@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt")
def test_the_env_hardly_page_faults_with_the_setting():
    """By default the count varies from run to run with glibc's heuristics (4-200 faults a step
    in seven runs), so only the setting's side is checked: a step allocates two sets of planes
    (6.6 MB, 1600 pages), and fewer than 2% of those pages are faulted in (4-11 measured)."""
    kept = _run(ENV_SCRIPT)
    pages = 2 * 1024 * (2 * 2 + 4) * 100 * 4 // 4096
    assert kept["outcome"] == "set" and kept["faults"] < 0.02 * pages, kept


@pytest.mark.parametrize(("env", "expect"), [
    ({"DCOMM_KEEP_FREED_MEMORY": "0"}, "off"),
    ({"DCOMM_KEEP_FREED_MEMORY": "off"}, "off"),
    ({"MALLOC_TRIM_THRESHOLD_": "1000000"}, "user"),
])
def test_opt_outs_leave_malloc_alone(monkeypatch, env, expect):
    for k in ("DCOMM_KEEP_FREED_MEMORY", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_"):
        monkeypatch.delenv(k, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.setattr(memory, "_state", [None])
    assert memory.keep_freed_memory() == expect
    assert memory.describe() == f"malloc defaults ({expect})"
    monkeypatch.setenv("DCOMM_KEEP_FREED_MEMORY", "1")
    assert memory.keep_freed_memory() == expect  # once per process: the first outcome stays
