"""dcomm.memory: glibc keeps freed memory, so the grid env stops page-faulting its planes back in."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from dcomm import memory

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# 150 auto-resetting steps of 1024 envs; prints the outcome and the minor page faults per step
# over the last 100 (after the warm-up)
SCRIPT = """
import json, resource, torch
from dcomm.memory import keep_freed_memory
outcome = keep_freed_memory()
from dcomm.rl import GROUP, GridNavConfig, GridNavEnv
torch.set_num_threads(1)
env = GridNavEnv(GridNavConfig("gridnav", 10, 2, 50, 1024, 1.0, 0.1, 0.1), seed=0)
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


def _run(**env: str) -> dict:
    clean = {k: v for k, v in os.environ.items()
             if k not in ("DCOMM_KEEP_FREED_MEMORY", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")}
    out = subprocess.run([sys.executable, "-c", SCRIPT], env={**clean, **env}, capture_output=True,
                         text=True, check=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not GLIBC, reason="glibc's mallopt")
def test_keeping_freed_memory_removes_the_env_page_faults():
    kept, default = _run(), _run(DCOMM_KEEP_FREED_MEMORY="0")
    assert kept["outcome"] == "set" and default["outcome"] == "off"
    assert default["faults"] > 20, default  # glibc trims the freed planes and faults them back in
    assert kept["faults"] < default["faults"] / 10, (kept, default)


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
