"""The tangential laws against exact theory: the tables of docs/validation.md §4, for both histories
of the VQZ TFD (`slip-profile`, the default, and `algorithm-3.1`, the paper's printed branches).

1. Driven impacts: the exact (MDR spring bed) δ_n(t), δ_t(t) of elastic oblique impacts of an
   aluminium sphere (R = 5 mm, rigid flat, v_n = 0.5 m/s) fed to the single-contact driver
   (`elastic`): the largest |Q − Q_exact| / max|Q_exact| over the whole contact; for Algorithm 3.1
   also over the steps before it first leaves the paper's domain (s·Q < 0 or s·Q* < 0, s the
   excursion sign); the rebound Ψ2 of the exact impact and the one the driven Q would give
   (impulse balance).
2. Random walks of P and δ_t (tests/tangential_support.py): rms(Q − Q_exact) / max|Q_exact|, and
   the invariants of exact theory (the excess over each, / μP_max).
3. 2-D paths at constant P against the vector spring bed (a reference model, not exact):
   the largest |Q − Q_bed| / μP along each path.

    python benchmarks/tangential_exact.py      # ~1 min
"""
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the exact references and the aluminium sphere live with the tests

import mdr_reference as ref  # noqa: E402
import tangential_support as alu  # noqa: E402
from epdem import materials as M  # noqa: E402

HISTORIES = ("slip-profile", "algorithm-3.1")


def drive(sc, dn, dt):
    dn = np.ascontiguousarray(dn, np.float64)
    out_f = np.zeros((dn.size, 7))
    sc.displacement_driven(dn, np.ascontiguousarray(dt, np.float64), out_f, np.zeros((dn.size, 2), np.int32))
    return out_f[:, 0], out_f[:, 1], out_f[:, 2]


def driven_impacts(drivers):
    print("| Ψ1 | Ψ2 exact | slip profile: max err | Ψ2 of its Q | Algorithm 3.1: max err | inside the paper's domain "
          "| steps inside | Ψ2 of its Q |")
    print("|---|---|---|---|---|---|---|---|")
    w = (1.0 + alu.MASS * alu.R**2 / alu.INERTIA) / alu.MASS
    to_psi = alu.KAPPA / (alu.MU * alu.V_N)
    for psi in alu.PSI1:
        h = alu.impact(psi)
        dt = h["t"][1] - h["t"][0]
        v_t = psi * alu.MU * alu.V_N / alu.KAPPA
        cells = [f"{psi}", f"{to_psi * h['v_t_out']:.4f}"]
        for history in HISTORIES:
            _p, q, qs = drive(drivers[history], h["delta_n"], h["delta_t"])
            err = np.abs(q - h["q"]) / np.abs(h["q"]).max()
            cells.append(f"{err.max():.3f}")
            if history == "algorithm-3.1":
                inside = (qs == 0.0) | (np.sign(q) * np.sign(qs) >= 0.0)
                first_out = inside.size if inside.all() else int(np.argmin(inside))
                cells += [f"{err[:first_out].max() if first_out else 0.0:.3f}", f"{first_out / inside.size:.2f}"]
            cells.append(f"{to_psi * (v_t - w * q.sum() * dt):.4f}")
        print("| " + " | ".join(cells) + " |")


def random_walks(drivers):
    print("| history | rms error, seeds 1–4 | step bound | rise of P at fixed δ_t | fall of P at fixed δ_t |")
    print("|---|---|---|---|---|")
    for history in HISTORIES:
        rms = []
        for seed in (1, 2, 3, 4):
            dn, dt = alu.random_walk_history(seed)
            _p, q_ex = ref.driven(alu.BED, dn, dt)
            _p, q, _qs = drive(drivers[history], dn, dt)
            rms.append(float(np.sqrt(np.mean((q - q_ex) ** 2)) / np.abs(q_ex).max()))
        worst = np.zeros(4)
        for seed in (5, 6, 7):
            dn, dt = alu.held_walk_history(seed)
            for sign in (1.0, -1.0):
                p, q, _qs = drive(drivers[history], dn, sign * dt)
                worst = np.maximum(worst, alu.invariant_excess(dn, sign * dt, p, q))
        print(f"| {history} | {', '.join(f'{r:.4f}' for r in rms)} | "
              + " | ".join(f"{max(x, 0.0):.1e}" for x in worst[:3]) + " |")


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
    print("| path (lengths in μP/K_T0) | slip profile: max abs(Q − Q_bed) / μP | Algorithm 3.1 |")
    print("|---|---|---|")
    for name, pts in paths.items():
        path = pts * scale
        bed = alu.vector_bed_path(path)
        errs = [np.abs(path_q(f"elastic:{h}", alu.DELTA_N, np.diff(path, axis=0)) - bed).max() / phi for h in HISTORIES]
        print(f"| {name} | " + " | ".join(f"{e:.3f}" for e in errs) + " |")


def main():
    from epdem.kernels import runtime
    runtime.init()
    from epdem.kernels.contact_model import ContactModel, ModelConfig
    from epdem.kernels.single_contact import SingleContact

    drivers = {}
    for history in HISTORIES:
        sc = SingleContact(ContactModel(ModelConfig.for_model("elastic", tangential_history=history)))
        sc.set_pair(M.pair_constants("elastic", alu.ALU, None), alu.R, 1.0)
        drivers[history] = sc
    driven_impacts(drivers)
    print()
    random_walks(drivers)
    print()
    planar_paths()


if __name__ == "__main__":
    main()
