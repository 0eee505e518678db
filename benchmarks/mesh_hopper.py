"""The main-job hopper with analytic walls (scenes/hopper.yaml) against the same hopper as a triangle mesh
(scenes/hopper-mesh.yaml, and a finer mesh written by scenes/geometry/make_hopper_stl.py): the steady
discharge rate of each seed, and the wall time of the stepping loop, run A/B/A/B on one thread so that a
noisy machine loads both alike.

    python benchmarks/mesh_hopper.py                                   # seeds 1-3, the shipped 1024-triangle mesh
    python benchmarks/mesh_hopper.py --seeds 1 2 3 4 5 6 --segments 256 --rings 10   # and a 10240-triangle one
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(scene: Path, seed: int, out: Path) -> dict:
    """One run (no recording, no ledger, one thread): its wall time and steady discharge rate."""
    summary = out / f"{scene.stem}-{seed}.json"
    subprocess.run([sys.executable, "-m", "epdem", "run", str(scene), "--threads", "1", "--no-record", "--no-ledger",
                    "--set", f"particles.0.seed={seed}", "--summary", str(summary)],
                   check=True, capture_output=True, text=True)
    s = json.loads(summary.read_text())
    return dict(wall=s["wall_time_s"], rate=1e3 * s["discharge"]["steady_rate_kg_s"])


def fine_mesh_scene(out: Path, segments: int, rings: int) -> Path:
    """scenes/hopper-mesh.yaml pointed at a mesh of ``segments`` sides and ``rings`` bands each on the cone
    and the bin."""
    stl = out / f"hopper-{segments}x{rings}.stl"
    subprocess.run([sys.executable, str(ROOT / "scenes" / "geometry" / "make_hopper_stl.py"), "--segments",
                    str(segments), "--cone-rings", str(rings), "--bin-rings", str(rings), "--out", str(stl)],
                   check=True, capture_output=True)
    text = (ROOT / "scenes" / "hopper-mesh.yaml").read_text().replace("file: geometry/hopper.stl", f"file: {stl}")
    scene = out / f"hopper-mesh-{segments}x{rings}.yaml"
    scene.write_text(text)
    return scene


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--segments", type=int, help="also a mesh of this many sides")
    ap.add_argument("--rings", type=int, default=10, help="its bands on the cone and on the bin")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        scenes = [ROOT / "scenes" / "hopper.yaml", ROOT / "scenes" / "hopper-mesh.yaml"]
        if a.segments:
            scenes.append(fine_mesh_scene(out, a.segments, a.rings))
        results = {s.stem: [] for s in scenes}
        for seed in a.seeds:
            for scene in scenes:
                r = run(scene, seed, out)
                results[scene.stem].append(r)
                print(f"seed {seed}  {scene.stem:<24} rate {r['rate']:6.2f} g/s  wall {r['wall']:6.2f} s", flush=True)
    base = results[scenes[0].stem]
    for name, rs in results.items():
        rates = [r["rate"] for r in rs]
        ratios = [r["wall"] / b["wall"] for r, b in zip(rs, base)]
        spread = statistics.stdev(rates) if len(rates) > 1 else 0.0
        print(f"{name:<24} rate {statistics.mean(rates):6.2f} ± {spread:.2f} g/s (min {min(rates):.2f}, max "
              f"{max(rates):.2f}); wall / analytic per seed: {', '.join(f'{q:.2f}' for q in ratios)}")


if __name__ == "__main__":
    main()
