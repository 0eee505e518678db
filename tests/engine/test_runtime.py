"""epdem.kernels.runtime.init pins Taichi's CPU workers to CPUs of their own (each case in a subprocess:
Taichi is initialised once per process)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

REPORT = """
import json, os, sys
from epdem.kernels import runtime
s = runtime.init(threads={threads})
print(json.dumps({{"workers": s["pinned_workers"],
                   "cpus": [sorted(os.sched_getaffinity(t)) for t in s["pinned_workers"]]}}))
"""


def pinned(threads, **env):
    out = subprocess.run([sys.executable, "-c", REPORT.format(threads=threads)],
                         capture_output=True, text=True, check=True, env={**os.environ, **env})
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2
                    or not Path("/proc/self/task").is_dir(), reason="needs Linux and two CPUs")
def test_two_workers_each_get_a_cpu_of_their_own():
    got = pinned(2)
    assert len(got["workers"]) == 2 and len(set(got["workers"])) == 2
    assert all(len(c) == 1 for c in got["cpus"])  # each pinned to one CPU
    assert got["cpus"][0] != got["cpus"][1]  # and not the same one


def test_nothing_is_pinned_on_one_thread_or_when_switched_off():
    assert pinned(1)["workers"] == []
    assert pinned(2, EPDEM_PIN_THREADS="0")["workers"] == []


def test_f64_is_refused_in_one_line_where_the_backend_cannot_run_it():
    from epdem.kernels.backend import Backend

    assert Backend("cpu", 2, f64=True).precision_refusal("f64") is None
    assert Backend("vulkan", None, f64=True).precision_refusal("f32") is None
    no_f64 = Backend("vulkan", None, f64=False).precision_refusal("f64")
    assert "shaderFloat64" in no_f64 and no_f64.endswith("use --precision f32") and "\n" not in no_f64
    assert Backend("vulkan", None, f64=True).precision_refusal("f64") is None


CACHE_REPORT = """
import json
import taichi as ti
from epdem.kernels import runtime
runtime.init()
cfg = ti.lang.impl.current_cfg()
print(json.dumps({"folder": cfg.offline_cache_file_path, "limit": cfg.offline_cache_max_size_of_files,
                  "expected_limit": runtime.CACHE_BYTES}))
"""


def test_the_kernel_cache_is_a_folder_of_epdems_own_with_room_for_the_suite(tmp_path):
    """Every Taichi process evicts kernels at exit from its cache folder while that cache is over its
    own limit (100 MB by default), so a folder shared with Taichi's defaults loses epdem's kernels;
    epdem's folder is its own, under XDG_CACHE_HOME, and Taichi is told its 1 GiB limit."""
    env = {k: v for k, v in os.environ.items() if k != "EPDEM_TAICHI_CACHE"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", CACHE_REPORT], capture_output=True, text=True, check=True, env=env)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert Path(got["folder"]) == tmp_path / "epdem" / "taichi"
    assert got["limit"] == got["expected_limit"] == 1 << 30
