"""`epdem contact`: drive one contact through a displacement or force history.

CSV contract (README): input columns ``overlap,tangential`` (m; displacement-driven)
or ``normal_force,tangential_force`` (N; force-driven), one row per step, a header
row. Output repeats the inputs and adds normal_force, tangential_force, q_star,
p_max, delta_p, overlap/tangential (force-driven), normal_branch, tangential_branch.
"""
from __future__ import annotations

import csv
import difflib
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import materials as M
from .errors import UserError
from .yaml_io import load_yaml

MATERIAL_KEYS = ("youngs_modulus", "poisson_ratio", "yield_stress", "friction", "radius", "radius_i", "radius_j",
                 "restitution", "C_a", "K_c", "normal_stiffness", "tangential_stiffness", "density")
OUTPUT_COLUMNS = ("overlap", "tangential", "normal_force", "tangential_force", "q_star", "p_max", "delta_p",
                  "normal_branch", "tangential_branch")

# Table 1 of the paper: P_max, Q_max, P_Qbg (N) and the paper's reported values
PAPER_HISTORIES = {
    "A": dict(p_max=1500.0, q_max=270.0, p_qbg=300.0, beta_md=0.9716, beta_pm=0.6192, beta_fe=0.5545, q_pm=295.5),
    "B": dict(p_max=500.0, q_max=90.0, p_qbg=100.0, beta_md=0.9716, beta_pm=0.8063, beta_fe=0.7352, q_pm=93.1),
    "C": dict(p_max=250.0, q_max=45.0, p_qbg=50.0, beta_md=0.9743, beta_pm=0.8839, beta_fe=0.8309, q_pm=46.2),
    "D": dict(p_max=2600.0, q_max=500.0, p_qbg=2600.0, beta_md=None, beta_pm=0.6693, beta_fe=0.6887, q_pm=None),
}


def load_material(spec: str) -> tuple[M.Material, float, float]:
    """A preset name or a YAML file -> (Material, R_i, R_j)."""
    if spec in M.PRESETS:
        return M.PRESETS[spec]()
    path = Path(spec)
    if not path.exists():
        raise UserError(f"--material: {spec!r} is neither a preset ({', '.join(M.PRESETS)}) nor a file")
    data = load_yaml(path.read_text(encoding="utf-8"), spec)
    if not isinstance(data, dict):
        raise UserError(f"{spec}: expected a mapping of material keys")
    for key in data:
        if key not in MATERIAL_KEYS:
            hint = difflib.get_close_matches(str(key), MATERIAL_KEYS, n=1)
            raise UserError(f"{spec}: unknown key {key!r}" + (f" (did you mean {hint[0]!r}?)" if hint else
                            f" (allowed: {', '.join(MATERIAL_KEYS)})"))

    def num(key, default=None, required=False, positive=True):
        if key not in data:
            if required:
                raise UserError(f"{spec}: {key}: missing (required)")
            return default
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise UserError(f"{spec}: {key}: must be a number (got {v!r})")
        if positive and v <= 0:
            raise UserError(f"{spec}: {key}: must be > 0 (got {v})")
        return float(v)

    nu = num("poisson_ratio", required=True, positive=False)
    if not -1.0 < nu < 0.5:
        raise UserError(f"{spec}: poisson_ratio: must be in (-1, 0.5) (got {nu})")
    r = num("radius")
    r_i, r_j = num("radius_i", r), num("radius_j", r)
    if r_i is None or r_j is None:
        raise UserError(f"{spec}: radius: missing (give radius, or radius_i and radius_j)")
    mu = num("friction", 0.5, positive=False)
    if mu < 0:
        raise UserError(f"{spec}: friction: must be >= 0 (got {mu})")
    mat = M.Material(youngs_modulus=num("youngs_modulus", required=True), poisson_ratio=nu, friction=mu,
                     density=num("density"), restitution=num("restitution"), yield_stress=num("yield_stress"),
                     normal_stiffness=num("normal_stiffness"), tangential_stiffness=num("tangential_stiffness"))
    if mat.restitution is not None and mat.restitution > 1:
        raise UserError(f"{spec}: restitution: must be in (0, 1] (got {mat.restitution})")
    c_a, k_c = num("C_a"), num("K_c", positive=False)
    if mat.yield_stress is not None and (c_a is not None or k_c is not None):
        r_star = M.effective_radius(r_i, r_j)
        if c_a is None or k_c is None:
            raise UserError(f"{spec}: give both C_a (m/N) and K_c (1/N), or neither (then they are calibrated)")
        mat = replace(mat, ca_hat=c_a * mat.yield_stress * r_star, kc_hat=k_c * mat.yield_stress * r_star**2)
    return mat, r_i, r_j


def ensure_plastic_coefficients(mat: M.Material, r_star: float, e_star: float, p_range=None, log=print) -> M.Material:
    """Calibrate C_a, K_c against Kogut–Etsion when the material does not give them."""
    if mat.yield_stress is None or (mat.ca_hat is not None and mat.kc_hat is not None):
        return mat
    from . import calibration
    p_y = M.yield_force(e_star, r_star, mat.yield_stress)
    lo, hi = p_range if p_range else (2.0 * p_y, 100.0 * p_y)
    cal = calibration.calibrate(e_star, r_star, mat.poisson_ratio, mat.yield_stress, lo, hi)
    log(f"calibrated plastic coefficients (Kogut–Etsion fit over {lo:.4g}–{hi:.4g} N): "
        f"C_a = {cal.c_a:.4g} m/N, K_c = {cal.k_c:.4g} 1/N (C_a σ_Y R* = {cal.ca_hat:.4g}, "
        f"K_c σ_Y R*² = {cal.kc_hat:.4g}, rms {100 * cal.rms_error:.1f} %)")
    return replace(mat, ca_hat=cal.ca_hat, kc_hat=cal.kc_hat)


def read_history(path: str) -> tuple[str, np.ndarray, np.ndarray]:
    """-> (mode, column a, column b) with mode 'displacement' or 'force'."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"--history: file {path!r} not found")
    with p.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise UserError(f"{path}: empty file (expected a header row: overlap,tangential)")
    header = [h.strip() for h in rows[0]]
    if {"overlap", "tangential"} <= set(header):
        mode, names = "displacement", ("overlap", "tangential")
    elif {"normal_force", "tangential_force"} <= set(header):
        mode, names = "force", ("normal_force", "tangential_force")
    else:
        raise UserError(f"{path}: header {','.join(header)!r} lacks the columns overlap,tangential "
                        f"(or normal_force,tangential_force for a force-driven history)")
    cols = [header.index(n) for n in names]
    data = np.empty((len(rows) - 1, 2))
    for r, row in enumerate(rows[1:], start=2):
        for c, ci in enumerate(cols):
            try:
                v = float(row[ci])
            except (IndexError, ValueError):
                raise UserError(f"{path}: line {r}: column {names[c]!r} is not a number "
                                f"({row[ci] if ci < len(row) else 'missing'!r})") from None
            if not math.isfinite(v):
                raise UserError(f"{path}: line {r}: column {names[c]!r} is not finite ({v})")
            data[r - 2, c] = v
    if len(data) == 0:
        raise UserError(f"{path}: no data rows after the header")
    return mode, data[:, 0].copy(), data[:, 1].copy()


class ContactDriver:
    """One compiled single-contact model for a material."""

    def __init__(self, model_name: str, mat: M.Material, r_i: float, r_j: float, log=print,
                 normal_unloading: str = M.DEFAULT_NORMAL_UNLOADING,
                 tangential_history: str = M.DEFAULT_TANGENTIAL_HISTORY):
        for option, value, choices in (("--normal-unloading", normal_unloading, M.NORMAL_UNLOADING_LAWS),
                                       ("--tangential-history", tangential_history, M.TANGENTIAL_HISTORIES)):
            if value not in choices:
                raise UserError(f"{option}: unknown value {value!r}; use one of: " + ", ".join(choices))
        from epdem.kernels import runtime
        runtime.init()
        from epdem.kernels.contact_model import ContactModel, ModelConfig
        from epdem.kernels.single_contact import SingleContact
        self.r_star = M.effective_radius(r_i, r_j)
        e_star = M.effective_modulus(mat, mat)
        if model_name == "elastoplastic":
            mat = ensure_plastic_coefficients(mat, self.r_star, e_star, log=log)
        constants = M.pair_constants(model_name, mat, mat, where="--material")
        m_star = 0.0
        if mat.density:
            m_i = mat.density * 4.0 / 3.0 * math.pi * r_i**3
            m_j = mat.density * 4.0 / 3.0 * math.pi * r_j**3
            m_star = m_i * m_j / (m_i + m_j)
        self.model_name = model_name
        self.material = mat
        self.driver = SingleContact(ContactModel(ModelConfig.for_model(model_name, friction=mat.friction > 0,
                                                                       normal_unloading=normal_unloading,
                                                                       tangential_history=tangential_history)))
        self.driver.set_pair(constants, self.r_star, m_star)

    def run(self, mode: str, a: np.ndarray, b: np.ndarray) -> dict[str, np.ndarray]:
        n = len(a)
        out_f = np.zeros((n, 7))
        out_i = np.zeros((n, 2), np.int32)
        if mode == "displacement":
            self.driver.displacement_driven(a, b, out_f, out_i)
            overlap, tangential = a, b
        else:
            self.driver.force_driven(a, b, out_f, out_i)
            overlap, tangential = out_f[:, 5].copy(), out_f[:, 6].copy()
        return dict(overlap=overlap, tangential=tangential, normal_force=out_f[:, 0], tangential_force=out_f[:, 1],
                    q_star=out_f[:, 2], p_max=out_f[:, 3], delta_p=out_f[:, 4],
                    normal_branch=out_i[:, 0], tangential_branch=out_i[:, 1])


def write_csv(path: str, result: dict[str, np.ndarray]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(OUTPUT_COLUMNS)
        for k in range(len(result["overlap"])):
            w.writerow([f"{result[c][k]:.17g}" if c not in ("normal_branch", "tangential_branch")
                        else int(result[c][k]) for c in OUTPUT_COLUMNS])


def record_rrd(path: str, runs: list[tuple[str, dict[str, np.ndarray]]], name: str) -> dict:
    """Record the P–δn and Q–δ loops of each (label, result) run as one tracked contact, on a common
    step timeline. Each loop strip is re-logged about 200 times over the history (the file grows with
    the square of the re-logs; the whole loop is always written at the end)."""
    from .recording import Recorder
    steps = max(len(result["overlap"]) for _, result in runs)
    rec = Recorder(path, scene_name=name, tracked_contacts=len(runs), loop_every=max(1, steps // 200))
    try:
        for k in range(steps):
            rec.set_time(k, float(k))
            for index, (label, result) in enumerate(runs):
                if k < len(result["overlap"]):
                    rec.log_contact(index, overlap=float(result["overlap"][k]),
                                    normal_force=float(result["normal_force"][k]),
                                    tangential=float(result["tangential"][k]),
                                    tangential_force=float(result["tangential_force"][k]),
                                    q_star=float(result["q_star"][k]), label=label)
    finally:
        info = rec.close()
    return info


# ------------------------------------------------------------ paper histories
def paper_history(name: str, steps: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Force history of Table 1 / Fig. 8 as we reconstruct it (docs/contact-models.md).

    A–C: P rises linearly 0 → P_max; Q stays 0 until P = P_Qbg, then rises in
    proportion to P up to Q_max at P_max; the path is then retraced back to zero
    (the loading history is symmetric in time). D (P_Qbg = P_max): P rises to
    P_max = 2600 N, then Q goes 0 → Q_max → 0 at constant P (Fig. 6).
    """
    h = PAPER_HISTORIES[name]
    t = np.linspace(0.0, 1.0, steps)
    if h["p_qbg"] >= h["p_max"]:
        p = np.concatenate([h["p_max"] * t, np.full(2 * steps, h["p_max"])])
        q = np.concatenate([np.zeros(steps), h["q_max"] * t, h["q_max"] * t[::-1]])
        return p, q
    p_up = h["p_max"] * t
    q_up = np.where(p_up > h["p_qbg"], h["q_max"] * (p_up - h["p_qbg"]) / (h["p_max"] - h["p_qbg"]), 0.0)
    return np.concatenate([p_up, p_up[::-1]]), np.concatenate([q_up, q_up[::-1]])


def tangential_restitution(delta: np.ndarray, q: np.ndarray) -> float:
    """β of eq. (4.1) in the text's reading: √(area under unloading / area under loading)."""
    dd = np.diff(delta)
    qm = 0.5 * (q[1:] + q[:-1])
    loading = np.sum(np.where(dd > 0, dd * qm, 0.0))
    unloading = -np.sum(np.where(dd < 0, dd * qm, 0.0))
    return math.sqrt(unloading / loading) if loading > 0 else float("nan")


def paper_runs(names, log=print, normal_unloading: str = M.DEFAULT_NORMAL_UNLOADING,
               tangential_history: str = M.DEFAULT_TANGENTIAL_HISTORY) -> list[tuple[str, str, dict[str, np.ndarray]]]:
    """(history, model, driver result) for each history of Table 1 through the elastic and
    elasto-plastic models, force-driven."""
    mat, r_i, r_j = M.PRESETS["aluminium-paper"]()
    drivers = {m: ContactDriver(m, mat, r_i, r_j, log=log, normal_unloading=normal_unloading,
                                tangential_history=tangential_history)
               for m in ("elastic", "elastoplastic")}
    return [(name, model, drv.run("force", *paper_history(name))) for name in names for model, drv in drivers.items()]


def paper_table(runs) -> list[dict]:
    """Q_max and β of each paper run beside the paper's values."""
    rows = []
    for name, model, res in runs:
        ref = PAPER_HISTORIES[name]
        rows.append(dict(history=name, model=model, q_max=float(np.max(np.abs(res["tangential_force"]))),
                         beta=tangential_restitution(res["tangential"], res["tangential_force"]),
                         paper_beta=ref["beta_md"] if model == "elastic" else ref["beta_pm"],
                         paper_beta_fe=ref["beta_fe"], paper_q=ref["q_max"] if model == "elastic" else ref["q_pm"]))
    return rows


def format_paper_table(rows) -> str:
    def f(v, fmt):
        return "—" if v is None else format(v, fmt)
    lines = [f"{'hist':<5}{'model':<15}{'Q_max (N)':>10}{'paper Q':>10}{'beta':>9}{'paper beta':>12}{'diff %':>8}{'FEA beta':>10}"]
    for r in rows:
        diff = None if r["paper_beta"] is None else 100.0 * (r["beta"] - r["paper_beta"]) / r["paper_beta"]
        lines.append(f"{r['history']:<5}{r['model']:<15}{r['q_max']:>10.1f}{f(r['paper_q'], '.1f'):>10}"
                     f"{r['beta']:>9.4f}{f(r['paper_beta'], '.4f'):>12}{f(diff, '+.1f'):>8}{f(r['paper_beta_fe'], '.4f'):>10}")
    lines.append("elastic = Hertz + the VQZ TFD, force-driven (the paper's MD curves); elastoplastic = the VQZ "
                 "NFD + TFD, force-driven by the same history (the paper drove Algorithm 3.1 with finite-element "
                 "displacements, which we do not have: its beta_pm and Q_max are for reference).")
    return "\n".join(lines)
