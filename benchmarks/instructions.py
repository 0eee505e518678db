"""Instructions per step, per contact and per rebuild, by model, counted by valgrind's callgrind.

Instruction counts do not depend on the machine's load, unlike times: they tell whether a model
costs more because it executes more instructions or because it executes them more slowly, and
they compare two versions of the code exactly on a machine too noisy to time them. For each model,
the LIGGGHTS hopper (scenes/bench/hopper-liggghts.yaml) is loaded on one thread and discharged
for --settle steps, all under `valgrind --tool=callgrind --instr-atstart=no` (nothing counted);
then the counting is switched on (`callgrind_control -i on`) for --steps steps of
DEMEngine.step() (Algorithm 3.1 sees P rise and fall as in a run: repeated force passes at fixed
positions would hold P and take its constant-P lines only), dumped, switched on again for
--rebuilds rebuilds of the neighbour list alone, and dumped. A step's count is that of the steps
less the rebuilds that fell among them, so a rebuild more or less in one model's window does not
skew the comparison. The Taichi offline cache should be warm (run the scene once first), or the
first launches' compilation is slow under valgrind.

A model may name the VQZ TFD's history, as ``elastoplastic:algorithm-3.1`` (the scene key
tangential_history).

    python benchmarks/instructions.py --models hertz-mindlin elastoplastic   # ~3 min per model
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = "scenes/bench/hopper-liggghts.yaml"


def count_in_this_process(model: str, settle: int, steps: int, rebuilds: int) -> None:
    """Runs under callgrind: settle uncounted, then dump the counts of `steps` steps and of
    `rebuilds` rebuilds as two parts; prints the contacts and the rebuilds among the steps."""
    from epdem.kernels import runtime

    runtime.init(threads=1)
    import taichi as ti

    from epdem.runner import Simulation
    from epdem.scene import load_scene

    name, _, history = model.partition(":")
    overrides = [f"contact_model={name}"] + ([f"tangential_history={history}"] if history else [])
    sim = Simulation(load_scene(str(ROOT / SCENE), overrides), ledger=False, log=lambda *a: None)
    eng = sim.engine
    sim.advance(settle)
    eng.rebuild()  # every kernel compiled and launched once before counting
    eng.step(1)
    ti.sync()

    def callgrind(*args):
        subprocess.run(["callgrind_control", *args, str(os.getpid())], check=True, capture_output=True)

    before = eng.rebuilds
    callgrind("-i", "on")
    eng.step(steps)
    ti.sync()
    callgrind("-d")  # part 1
    in_steps = eng.rebuilds - before
    for _ in range(rebuilds):
        eng.rebuild()
    ti.sync()
    callgrind("-d")  # part 2
    callgrind("-i", "off")
    print(f"contacts {sim.observe()['contacts']} rebuilds {in_steps}")


def counted(model: str, settle: int, steps: int, rebuilds: int) -> dict:
    """Instructions of the steps and of the rebuilds, the contacts and the rebuilds among the steps."""
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(["valgrind", "--tool=callgrind", "--instr-atstart=no",
                              f"--callgrind-out-file={tmp}/cg.out", sys.executable, __file__,
                              "--inner", model, str(settle), str(steps), str(rebuilds)],
                             capture_output=True, text=True, check=True, cwd=ROOT)
        # the two dumps are parts 1 (the steps) and 2 (the rebuilds): cg.out.1, cg.out.2
        parts = [int(re.search(r"^totals: (\d+)", (Path(tmp) / f"cg.out.{k}").read_text(), re.M).group(1))
                 for k in (1, 2)]
    found = re.search(r"contacts (\d+) rebuilds (\d+)", out.stdout)
    return dict(steps=parts[0], rebuilds=parts[1], contacts=int(found.group(1)),
                rebuilds_in_steps=int(found.group(2)))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="+", default=["hertz-mindlin", "elastoplastic"])
    p.add_argument("--settle", type=int, default=2000, help="discharge steps before counting")
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--rebuilds", type=int, default=2)
    p.add_argument("--inner", nargs=4, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.inner:
        count_in_this_process(a.inner[0], *map(int, a.inner[1:]))
        return
    missing = [tool for tool in ("valgrind", "callgrind_control") if shutil.which(tool) is None]
    if missing:
        sys.exit(f"instructions.py: {' and '.join(missing)} not found: install valgrind (apt-get install -y valgrind)")
    per_step = {}
    for model in a.models:
        c = counted(model, a.settle, a.steps, a.rebuilds)
        rebuild = c["rebuilds"] / a.rebuilds
        step = (c["steps"] - c["rebuilds_in_steps"] * rebuild) / a.steps
        per_step[model] = step
        print(f"{model}: {step / 1e6:.2f} M instructions a step without its rebuilds, {step / c['contacts']:.0f} "
              f"per contact ({c['contacts']} contacts); a rebuild {rebuild / 1e6:.1f} M "
              f"({c['rebuilds_in_steps']} in the {a.steps} steps counted)", flush=True)
    base = per_step.get("hertz-mindlin")
    if base:
        print("per step / hertz-mindlin: " + ", ".join(f"{m} {v / base:.2f}" for m, v in per_step.items()))


if __name__ == "__main__":
    main()
