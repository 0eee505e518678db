"""Depth-averaged velocity and flow depth of the periodic chute (LIGGGHTS dump or epdem --state NPZ).

Definitions (the same for both codes; the layer is periodic in x and y, so every mobile sphere counts):
* depth-averaged velocity: mass-weighted mean v_x of the mobile spheres, Σ m v_x / Σ m
  (one density: m ∝ r³), which is LIGGGHTS' vcm(mobile,x);
* packing fraction φ(z): exact volume of every mobile sphere inside horizontal slabs of 0.25 mm
  (box section Lx × Ly = 0.06 × 0.06 m), smoothed by a 1 mm running mean;
* bulk φ: median of φ over the slabs between the 25th and 75th percentile of the centre heights;
* flow depth: z_top − z_bottom, the highest and the lowest heights where φ crosses φ_bulk / 2
  (linear interpolation between slab centres). z = 0 is the mid-plane of the base sphere centres
  (chute_base.txt: |z| ≤ 0.5 mm), so z_top is the free surface above the base.

    python benchmarks/liggghts/chute_profile.py /tmp/liggghts_ref/c0/dump_c0.chute
    python benchmarks/liggghts/chute_profile.py final.npz        # epdem run --state final.npz
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

SECTION = 0.06 * 0.06      # m², Lx × Ly of the reference chute
SLAB = 0.25e-3             # m
SMOOTH = 4                 # slabs in the running mean (1 mm)


def read_dump(path: Path) -> list[tuple[int, np.ndarray, list[str]]]:
    """LAMMPS/LIGGGHTS `dump custom` text: a list of (step, array, column names)."""
    frames = []
    lines = Path(path).read_text().splitlines()
    k = 0
    while k < len(lines):
        if lines[k].startswith("ITEM: TIMESTEP"):
            step = int(lines[k + 1])
            n = int(lines[k + 3])
            cols = lines[k + 8].split()[2:]
            data = np.array([list(map(float, ln.split())) for ln in lines[k + 9:k + 9 + n]]).reshape(n, len(cols))
            frames.append((step, data, cols))
            k += 9 + n
        else:
            k += 1
    return frames


def slab_volumes(z: np.ndarray, r: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Volume of each sphere (centre height z, radius r) inside each slab [edges[k], edges[k+1]], summed."""
    def cap(h):  # volume of the sphere below height h (relative to its centre), h clipped to [-r, r]
        h = np.clip(h, -r[:, None], r[:, None])
        return np.pi * (r[:, None] ** 2 * (h + r[:, None]) - (h ** 3 + r[:, None] ** 3) / 3.0)
    below = cap(edges[None, :] - z[:, None])
    return np.sum(np.diff(below, axis=1), axis=0)


def crossing(zc: np.ndarray, phi: np.ndarray, level: float, top: bool) -> float:
    above = np.flatnonzero(phi >= level)
    if above.size == 0:
        return float("nan")
    if top:
        k = above[-1]
        if k + 1 >= len(phi):
            return float(zc[k])
        z0, z1, p0, p1 = zc[k], zc[k + 1], phi[k], phi[k + 1]
    else:
        k = above[0]
        if k == 0:
            return float(zc[0])
        z0, z1, p0, p1 = zc[k - 1], zc[k], phi[k - 1], phi[k]
    return float(z0 + (level - p0) * (z1 - z0) / (p1 - p0))


def profile(z: np.ndarray, r: np.ndarray, vx: np.ndarray, section: float = SECTION) -> dict:
    lo = float(np.min(z - r)) - SLAB
    hi = float(np.max(z + r)) + SLAB
    edges = np.arange(lo, hi + SLAB, SLAB)
    phi = slab_volumes(z, r, edges) / (section * SLAB)
    phi_s = np.convolve(phi, np.ones(SMOOTH) / SMOOTH, mode="same")
    zc = 0.5 * (edges[:-1] + edges[1:])
    q25, q75 = np.percentile(z, [25, 75])
    bulk = float(np.median(phi_s[(zc >= q25) & (zc <= q75)]))
    z_top = crossing(zc, phi_s, 0.5 * bulk, True)
    z_bot = crossing(zc, phi_s, 0.5 * bulk, False)
    m = r ** 3
    # coarse velocity profile: 1 mm bins of centre height, mass-weighted v_x
    bins = np.arange(np.floor(z.min() * 1e3) / 1e3, z.max() + 1e-3, 1e-3)
    idx = np.digitize(z, bins) - 1
    vprof = [(float(bins[k] + 0.5e-3), float(np.sum(m[idx == k] * vx[idx == k]) / np.sum(m[idx == k])))
             for k in range(len(bins)) if np.any(idx == k)]
    return dict(n=int(len(z)), vx_mass_weighted=float(np.sum(m * vx) / np.sum(m)), vx_mean=float(np.mean(vx)),
                phi_bulk=bulk, z_top=z_top, z_bottom=z_bot, flow_depth=z_top - z_bot,
                vx_profile_1mm=dict(z=[round(a, 4) for a, _ in vprof], vx=[round(b, 5) for _, b in vprof]))


def profile_from_dump(path: Path, dt: float = 1.0e-5, with_profiles: str = "last") -> list[dict]:
    out = []
    frames = read_dump(path)
    for k, (step, data, cols) in enumerate(frames):
        c = {name: i for i, name in enumerate(cols)}
        res = profile(data[:, c["z"]], data[:, c["radius"]], data[:, c["vx"]])
        res = dict(time=round(step * dt, 6), step=step, **res)
        if with_profiles == "last" and k != len(frames) - 1:
            res.pop("vx_profile_1mm")
        out.append(res)
    return out


def profile_from_state(path: Path) -> dict:
    s = np.load(path)
    mob = ~s["frozen"].astype(bool)
    res = profile(s["position"][mob, 2], s["radius"][mob], s["velocity"][mob, 0])
    return dict(time=float(s["time"]), **res)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    for p in argv:
        if p.endswith(".npz"):
            print(json.dumps(profile_from_state(Path(p)), indent=1))
        else:
            frames = profile_from_dump(Path(p), with_profiles="none")
            for f in frames:
                print(f"t = {f['time']:.2f} s  n = {f['n']}  <vx>_m = {f['vx_mass_weighted']:.4f} m/s  "
                      f"phi_bulk = {f['phi_bulk']:.3f}  depth = {1e3 * f['flow_depth']:.2f} mm  "
                      f"(z {1e3 * f['z_bottom']:.2f} .. {1e3 * f['z_top']:.2f} mm)")


if __name__ == "__main__":
    main()
