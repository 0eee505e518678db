"""Instructions per force pass and per contact, by model, counted by valgrind's callgrind.

Instruction counts do not depend on the machine's load, unlike times: they tell whether a model
costs more because it executes more instructions or because it executes them more slowly. For
each model, the LIGGGHTS hopper (scenes/bench/hopper-liggghts.yaml) is loaded on one thread and
DEMEngine.force_pass() run 1 and then 1 + --passes times (40: the start-up varies by tens of
millions of instructions from one process to the next, a pass is ~12 M), each in its own process under
`valgrind --tool=callgrind` (a warm Taichi offline cache: run the scene once first, or the
compilation is counted too); the difference of the two totals over --passes is one pass.

    python benchmarks/instructions.py --models hertz-mindlin elastoplastic   # ~2.5 min per run
"""
import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = "scenes/bench/hopper-liggghts.yaml"


def passes_in_this_process(model: str, passes: int) -> None:
    sys.path.insert(0, str(ROOT))
    from kernels import runtime

    runtime.init(threads=1)
    import taichi as ti

    from app.runner import Simulation
    from app.scene import load_scene

    sim = Simulation(load_scene(str(ROOT / SCENE), [f"contact_model={model}"]), ledger=False, log=lambda *a: None)
    for _ in range(passes):
        sim.engine.force_pass()
    ti.sync()
    print(f"contacts {sim.observe()['contacts']}")


def counted(model: str, passes: int) -> tuple[int, int]:
    """(instructions of the whole process, contacts) for `passes` force passes under callgrind."""
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out",
                              sys.executable, __file__, "--inner", model, str(passes)],
                             capture_output=True, text=True, check=True, cwd=ROOT)
    total = int(re.search(r"Collected : (\d+)", out.stderr).group(1))
    return total, int(re.search(r"contacts (\d+)", out.stdout).group(1))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--models", nargs="+", default=["hertz-mindlin", "elastoplastic"])
    p.add_argument("--passes", type=int, default=40)
    p.add_argument("--inner", nargs=2, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.inner:
        passes_in_this_process(a.inner[0], int(a.inner[1]))
        return
    per_pass = {}
    for model in a.models:
        one, contacts = counted(model, 1)
        more, _ = counted(model, 1 + a.passes)
        per_pass[model] = (more - one) / a.passes
        print(f"{model}: {per_pass[model] / 1e6:.2f} M instructions a force pass, "
              f"{per_pass[model] / contacts:.0f} per contact ({contacts} contacts)", flush=True)
    base = per_pass.get("hertz-mindlin")
    if base:
        print("per pass / hertz-mindlin: " + ", ".join(f"{m} {v / base:.2f}" for m, v in per_pass.items()))


if __name__ == "__main__":
    main()
