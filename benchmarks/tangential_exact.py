"""The tangential laws against exact theory: the tables of docs/validation.md §4.

1. Driven impacts: the exact (MDR spring bed) δ_n(t), δ_t(t) of elastic oblique impacts of an
   aluminium sphere (R = 5 mm, rigid flat, v_n = 0.5 m/s) fed to the single-contact driver
   (`elastic`): the largest |Q − Q_exact| / max|Q_exact| over the whole contact and over the steps
   before the law first leaves the paper's domain (s·Q < 0 or s·Q* < 0, s the excursion sign);
   the rebound Ψ2 of the exact impact and the one the driven Q would give (impulse balance).
2. 2-D paths at constant P against the vector spring bed (a reference model, not exact):
   the largest |Q − Q_bed| / μP along each path.

    python benchmarks/tangential_exact.py      # ~30 s
"""
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the exact references and the aluminium sphere live with the tests

import tangential_support as alu  # noqa: E402
from epdem import materials as M  # noqa: E402


def driven_impacts(sc):
    print("| Ψ1 | max err, whole contact | max err, inside the paper's domain | steps inside | Ψ2 exact | Ψ2 of the driven Q |")
    print("|---|---|---|---|---|---|")
    w = (1.0 + alu.MASS * alu.R**2 / alu.INERTIA) / alu.MASS
    for psi in alu.PSI1:
        h = alu.impact(psi)
        dn = np.ascontiguousarray(h["delta_n"])
        out_f = np.zeros((dn.size, 7))
        sc.displacement_driven(dn, np.ascontiguousarray(h["delta_t"]), out_f, np.zeros((dn.size, 2), np.int32))
        q, qs = out_f[:, 1], out_f[:, 2]
        inside = (qs == 0.0) | (np.sign(q) * np.sign(qs) >= 0.0)
        first_out = inside.size if inside.all() else int(np.argmin(inside))
        err = np.abs(q - h["q"]) / np.abs(h["q"]).max()
        dt = h["t"][1] - h["t"][0]
        v_t = psi * alu.MU * alu.V_N / alu.KAPPA
        to_psi = alu.KAPPA / (alu.MU * alu.V_N)
        print(f"| {psi} | {err.max():.3f} | {err[:first_out].max() if first_out else 0.0:.3f} | "
              f"{first_out / inside.size:.2f} | {to_psi * h['v_t_out']:.4f} | {to_psi * (v_t - w * q.sum() * dt):.4f} |")


def planar_paths():
    path_q = alu.planar_path_driver(alu.ALU)
    scale, p = alu.slip_scale()
    phi = alu.MU * p
    th = np.linspace(0.0, 2.0 * math.pi, 400)
    paths = {
        "L below slip: 0.5 along x, then 0.5 along y": alu.polyline([(0, 0), (0.5, 0), (0.5, 0.5)], 300),
        "L into slip: 0.8 along x, then 1.5 along y": alu.polyline([(0, 0), (0.8, 0), (0.8, 1.5)], 300),
        "gross slip, then a 90° turn: 3 along x, 3 along y": alu.polyline([(0, 0), (3, 0), (3, 3)], 300),
        "circle of radius 0.5 from the origin": np.stack([0.5 * (1.0 - np.cos(th)), 0.5 * np.sin(th)], 1),
        "reversal with a sideways drift: 0.8 along x, back to −0.8 while y moves 0.2":
            alu.polyline([(0, 0), (0.8, 0), (-0.8, 0.2)], 300),
    }
    print("| path (lengths in μP/K_T0) | max abs(Q − Q_bed) / μP |")
    print("|---|---|")
    for name, pts in paths.items():
        path = pts * scale
        q = path_q("elastic", alu.DELTA_N, np.diff(path, axis=0))
        print(f"| {name} | {np.abs(q - alu.vector_bed_path(path)).max() / phi:.3f} |")


def main():
    from epdem.kernels import runtime
    runtime.init()
    from epdem.kernels.contact_model import ContactModel, ModelConfig
    from epdem.kernels.single_contact import SingleContact

    sc = SingleContact(ContactModel(ModelConfig.for_model("elastic")))
    sc.set_pair(M.pair_constants("elastic", alu.ALU, None), alu.R, 1.0)
    driven_impacts(sc)
    print()
    planar_paths()


if __name__ == "__main__":
    main()
