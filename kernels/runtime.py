"""The one place where Taichi is initialised.

Everything that creates fields or compiles kernels calls :func:`init` first (it is
idempotent for the same settings). The float type chosen here (f64 by default) is
used for every field and struct in epdem; :func:`real` returns it.
"""
from __future__ import annotations

import os
import threading
from contextlib import contextmanager

import numpy as np
import taichi as ti

from . import backend as backends
from . import taichi_cache

_ARCHES = {"cpu": ti.cpu, "cuda": ti.cuda, "vulkan": ti.vulkan}
_PRECISIONS = {"f64": ti.f64, "f32": ti.f32}
CACHE_BYTES = 1 << 30  # the most Taichi's offline kernel cache may hold before it evicts kernels


def cache_folder() -> str:
    """The folder of epdem's offline kernel cache: EPDEM_TAICHI_CACHE, else a folder of epdem's own
    under the user's cache folder (XDG_CACHE_HOME, ~/.cache). Not Taichi's default folder: every
    Taichi process, even one that compiles nothing, evicts the least recently used quarter of the
    kernels in its cache folder at exit while that cache is over its own size limit (100 MB by
    default), and the suite's and shipped scenes' kernels take more, so any Taichi program run with
    the defaults (epdem's own Vulkan probe did) made the next runs compile again."""
    chosen = os.environ.get("EPDEM_TAICHI_CACHE")
    if chosen:
        return chosen
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "epdem", "taichi")
_current: dict | None = None


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None) -> dict:
    """Initialise Taichi once for this process and return the settings in force.

    A second call with the same settings is a no-op; with different settings it
    raises, since Taichi fields cannot outlive a re-initialisation.
    """
    global _current
    wanted = {"arch": arch, "precision": precision, "threads": threads}
    if _current is not None:
        if any(wanted[k] is not None and wanted[k] != _current[k] for k in ("arch", "precision")) or (
            threads is not None and threads != _current["threads"]
        ):
            raise RuntimeError(f"Taichi is already initialised with {_current}; cannot switch to {wanted}")
        return _current
    if arch not in _ARCHES:
        raise ValueError(f"arch must be one of {sorted(_ARCHES)}, got {arch!r}")
    if precision not in _PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(_PRECISIONS)}, got {precision!r}")
    kwargs = dict(
        arch=_ARCHES[arch],
        default_fp=_PRECISIONS[precision],
        default_ip=ti.i32,
        # a GPU arch that Taichi cannot start makes it warn on stderr and fall back to the CPU:
        # its warnings are held back during the start, so that epdem's refusal below is one line
        log_level=ti.WARN if arch == "cpu" else ti.ERROR,
        offline_cache=True,
        # Taichi's CFG optimization (store-to-load forwarding and dead-store elimination across
        # branches, ahead of LLVM's own) is ~75 % of the compile time of a stepping kernel (the
        # small elastoplastic hopper's serial kernel: 18.7 s → 4.8 s), so kernels compile without
        # it, but for the parallel stepping kernel (full_optimization), where it is worth 1-2 %
        # of a large run (`hertz-mindlin` on the LIGGGHTS reference hopper; CHANGELOG.md, 4ee98db)
        cfg_optimization=False,
        # Taichi empties the least recently used quarter of its cache whenever the cache passes
        # offline_cache_max_size_of_files (100 MB by default): the kernels of the shipped scenes,
        # models, precisions and backends take more, so every test-suite run compiled a part of
        # them again (each new engine's kernels are a few MB). 1 GiB holds them all (Taichi takes an int32).
        offline_cache_max_size_of_files=CACHE_BYTES,
        offline_cache_file_path=cache_folder(),
    )
    if threads is not None and arch == "cpu":
        kwargs["cpu_max_num_threads"] = int(threads)
    ti.init(**kwargs)
    ti.set_logging_level(ti.WARN)
    cfg = ti.lang.impl.current_cfg()
    if cfg.offline_cache:  # before the first kernel compile, where Taichi first takes the cache's lock
        taichi_cache.join(cfg.offline_cache_file_path)
    got = cfg.arch
    if got != _ARCHES[arch]:
        raise RuntimeError(f"Taichi could not start the {arch} backend (it fell back to {got})")
    found = backends.probe(arch)
    refusal = found.precision_refusal(precision)
    if refusal:
        raise ValueError(refusal)
    _current = {"arch": arch, "precision": precision, "threads": threads, "backend": found,
                "pinned_workers": _pin_cpu_workers() if found.pins_workers else []}
    return _current


def _thread_run_times() -> dict[int, int]:
    """Nanoseconds each thread of this process has run (Linux's /proc/self/task/*/schedstat)."""
    times = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                times[int(tid)] = int(f.read().split()[0])
        except (OSError, ValueError, IndexError):
            pass
    return times


def _pin_cpu_workers() -> list[int]:
    """Pin each of Taichi's CPU worker threads to a CPU of its own; returns their thread ids.

    Taichi's workers sleep between parallel loops, and Linux may wake both on the CPU that woke
    them: on this project's 2-core machines an hour of stepping on 2 threads spent whole minutes
    at the speed of one thread with the two workers stacked on one CPU (docs/performance.md,
    "epdem against LIGGGHTS on the reference hopper"). The workers are told from the other
    threads by the run time they gain while a short parallel kernel runs. Nothing is pinned
    where that cannot be done exactly: not Linux, fewer CPUs allowed than workers, a worker not seen running, or
    EPDEM_PIN_THREADS=0."""
    workers_wanted = ti.lang.impl.current_cfg().cpu_max_num_threads
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if (os.environ.get("EPDEM_PIN_THREADS", "1") == "0" or workers_wanted < 2 or len(cpus) < workers_wanted
            or not os.path.isdir("/proc/self/task")):
        return []
    busy = ti.field(ti.f64, 1 << 16)

    @ti.kernel
    def spread_over_the_workers():
        for i in busy:
            s = 1.0 * i
            for _k in range(64):
                s = s * 0.5 + 1.0
            busy[i] = s

    spread_over_the_workers()
    ti.sync()
    before = _thread_run_times()
    for _ in range(5):
        spread_over_the_workers()
    ti.sync()
    after = _thread_run_times()
    main = threading.get_native_id()
    gained = sorted(((after[t] - before[t], t) for t in after if t in before and t != main), reverse=True)
    workers = [t for run, t in gained[:workers_wanted] if run > 0]
    if len(workers) < workers_wanted or (len(gained) > workers_wanted and gained[workers_wanted][0] > 0):
        return []  # not exactly workers_wanted threads ran: do not guess which are the workers
    for cpu, tid in zip(cpus, workers):
        os.sched_setaffinity(tid, {cpu})
    return workers


@contextmanager
def full_optimization():
    """Kernels first launched inside compile with Taichi's CFG optimization, which init() turns
    off. The same code compiled with and without it agrees to round-off, not bit for bit (the
    machine code LLVM generates from the two differs in its floating-point arithmetic)."""
    cfg = ti.lang.impl.current_cfg()
    before = cfg.cfg_optimization
    cfg.cfg_optimization = True
    try:
        yield
    finally:
        cfg.cfg_optimization = before


def real():
    """The Taichi float type of this run (ti.f64 or ti.f32)."""
    if _current is None:
        raise RuntimeError("epdem.kernels.runtime.init() must be called first")
    return _PRECISIONS[_current["precision"]]


def real_numpy():
    """The NumPy float type of this run (np.float64 or np.float32), for arrays handed to its fields."""
    return np.float32 if real() == ti.f32 else np.float64


def settings() -> dict | None:
    return _current


def backend() -> backends.Backend:
    """What this run's backend does differently (epdem.kernels.backend)."""
    if _current is None:
        raise RuntimeError("epdem.kernels.runtime.init() must be called first")
    return _current["backend"]
