"""Where a step's time goes on the LIGGGHTS reference hopper: the force kernel, a neighbour rebuild,
and whole steps, for one model and thread count (the numbers of docs/performance.md's lever table).

    python benchmarks/phases.py                                  # hertz-mindlin, 1 thread
    python benchmarks/phases.py --model elastoplastic --threads 2
    python benchmarks/phases.py --model elastoplastic:algorithm-3.1 --threads 2   # the TFD's other history

The hopper is first discharged for --settle steps (from the settled packing, so the contacts and
the particle order are those of a running discharge), then each phase is timed in chunks and the
fastest chunk is reported (these machines are noisy: compare two versions of the code by running
this command on each, alternately, rather than against numbers from another day):

* forces: the stepping kernel's force evaluation (pair and wall contacts, partner-force gather)
  without kick or drift, repeated at the same positions (DEMEngine.force_pass: each call advances
  the contact history as a step would, so it does a step's work);
* rebuild: the cell list and the contact rows (removal, binning, candidates, carry-over);
* step: velocity-Verlet steps through DEMEngine.step(n), rebuilds included, per step.

With one thread the engine steps serially (DEMEngine serial, since 3aab689: ~10 % faster here);
the 1-thread rows of docs/performance.md before that commit were measured through the parallel
loops, which `--serial off` reproduces.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fastest(fn, calls: int, chunks: int = 5) -> float:
    """Milliseconds per call of fn, the fastest of `chunks` chunks of calls // chunks calls."""
    import taichi as ti

    fn()
    ti.sync()
    per_chunk = max(1, calls // chunks)
    best = float("inf")
    for _ in range(chunks):
        t0 = time.perf_counter()
        for _ in range(per_chunk):
            fn()
        ti.sync()
        best = min(best, (time.perf_counter() - t0) / per_chunk * 1e3)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="hertz-mindlin")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--settle", type=int, default=2000, help="discharge steps before timing")
    from epdem.kernels.dem import SERIAL_CHOICES, SERIAL_HELP
    ap.add_argument("--serial", choices=list(SERIAL_CHOICES), default="auto", help=SERIAL_HELP)
    a = ap.parse_args(argv)

    from epdem.kernels import runtime

    runtime.init(threads=a.threads)
    from epdem.runner import Simulation
    from epdem.scene import load_scene

    name, _, history = a.model.partition(":")  # e.g. elastoplastic:algorithm-3.1 (the TFD's history)
    overrides = [f"contact_model={name}"] + ([f"tangential_history={history}"] if history else [])
    scene = load_scene(str(ROOT / "scenes/bench/hopper-liggghts.yaml"), overrides)
    sim = Simulation(scene, ledger=False, log=lambda *args: None,
                     serial=SERIAL_CHOICES[a.serial])
    eng = sim.engine
    sim.advance(a.settle)
    contacts = sim.observe()["contacts"] / eng.n
    forces = fastest(eng.force_pass, 200)
    rebuild = fastest(eng.rebuild, 50)
    r0 = eng.rebuilds
    step = fastest(lambda: eng.step(200), 10) / 200.0  # 11 calls of 200 steps
    rebuilds = eng.rebuilds - r0
    print(f"{a.model}, {a.threads} thread(s){', serial' if eng.serial else ''}, {eng.n} spheres, {contacts:.2f} pair contacts per sphere: "
          f"forces {forces:.3f} ms, rebuild {rebuild:.2f} ms, step {step:.3f} ms "
          f"({rebuilds} rebuilds in {11 * 200} steps)")


if __name__ == "__main__":
    main()
