"""`epdem study restitution`: normal restitution against impact speed, tangential rebound
against incidence, for each contact model.

One sphere (the paper's aluminium, E = 70 GPa, nu = 0.3, sigma_Y = 100 MPa, rho = 2700 kg/m³,
R = 5 mm, mu = 0.3) hits a rigid plane, no gravity, no damping for elastic/elastoplastic
(restitution 0.9 for the damped baselines; ``normal_stiffness`` for linear/walton-braun is
the Hertz secant P_Y/δ_Y at first yield). One engine per model serves every impact: its dt
is the auto dt at the highest speed, so slower impacts are resolved by more steps.

* Normal: v/v_Y from 0.01 to 100 against the finite-element fits (Jackson & Green or Kogut &
  Etsion loading, Jackson, Chusoipin & Green residual interference: the method of Jackson, Green
  & Marghitu 2010), Thornton (1997) = Thornton & Ning (1998) without adhesion, Johnson's fully
  plastic v^(-1/4) estimate, and the Kogut–Etsion loading + elastic unloading estimate
  (epdem.restitution_refs). ``elastoplastic`` runs with the default unloading law of its NFD and
  once more with each other law, as ``elastoplastic:<law>`` (normal_unloading).
* Oblique at 10 v_Y: Psi_2 against Psi_1 (Maw, Barber & Fawcett's normalisation) against
  exact elastic theory (Hertz + Mindlin–Deresiewicz by the method of dimensionality reduction,
  epdem.restitution_refs.exact_tangential_rebound), the gross-sliding line Psi_2 = Psi_1 − 4 chi and
  the no-slip (Mindlin) slope.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from . import common as C
from .. import materials as M
from .. import restitution_refs as RR

RADIUS = 5.0e-3
#: log-spaced 0.01–100 v_Y, plus the speeds of the NFD comparison table (NFD_TABLE_SPEEDS)
NFD_TABLE_SPEEDS = (2.0, 6.0, 10.0, 25.0, 50.0, 100.0)
SPEED_RATIOS = tuple(sorted(set(round(float(v), 12) for v in np.geomspace(0.01, 100.0, 13)) | set(NFD_TABLE_SPEEDS)))
#: the speed ranges of the high-speed log-slopes d ln e / d ln v reported for the NFD
LOG_SLOPE_RANGES = ((10.0, 50.0), (50.0, 100.0))
PSI1 = (0.1, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
OBLIQUE_SPEED_RATIO = 10.0
FRICTION = 0.3


def aluminium() -> dict:
    """The paper's aluminium (as scenes/impact-wall.yaml) with the baselines' constants."""
    mat = dict(youngs_modulus=70e9, poisson_ratio=0.3, density=2700.0, yield_stress=100e6, friction=FRICTION,
               restitution=0.9)
    e_star = M.effective_modulus(M.Material(youngs_modulus=mat["youngs_modulus"], poisson_ratio=mat["poisson_ratio"],
                                            friction=FRICTION, density=mat["density"]), None)
    p_y = M.yield_force(e_star, RADIUS, mat["yield_stress"])
    mat["normal_stiffness"] = M.hertz_secant_stiffness(e_star, RADIUS, p_y)
    return mat, e_star, p_y


def yield_speed() -> float:
    _mat, e_star, p_y = aluminium()
    m = 2700.0 * 4.0 / 3.0 * math.pi * RADIUS**3
    return float(RR.yield_velocity(e_star, RADIUS, m, p_y))


def model_runs(models) -> list:
    """(label, contact model, scene extras): ``elastoplastic`` with the default unloading law of its
    NFD, then ``elastoplastic:<law>`` for each other law (docs/contact-models.md "NFD unloading");
    ``elastic`` with the default history of its TFD, then ``elastic:<history>`` for each other
    (docs/contact-models.md "Tangential history")."""
    runs = []
    for model in models:
        runs.append((model, model, {}))
        if model == "elastoplastic":
            runs += [(f"{model}:{law}", model, {"normal_unloading": law})
                     for law in M.NORMAL_UNLOADING_LAWS if law != M.DEFAULT_NORMAL_UNLOADING]
        if model == "elastic":
            runs += [(f"{model}:{history}", model, {"tangential_history": history})
                     for history in M.TANGENTIAL_HISTORIES if history != M.DEFAULT_TANGENTIAL_HISTORY]
    return runs


def run(models, precision="f64", speeds=SPEED_RATIOS, psi1=PSI1, threads=None, log=print) -> dict:
    t0 = time.perf_counter()
    mat, e_star, _p_y = aluminium()
    v_y = yield_speed()
    nu = mat["poisson_ratio"]
    kappa = M.mindlin_ratio(nu)
    angles = [math.degrees(math.atan(p * FRICTION / kappa)) for p in psi1]
    jobs = []
    runs = model_runs(models)
    for label, model, extra in runs:
        scene = C.sphere_on_wall_scene(f"restitution-{label.replace(':', '-')}", {"aluminium": mat}, RADIUS,
                                       max(speeds) * v_y, model, "aluminium", extra)
        variants = [dict(velocity=C.oblique_velocity(s * v_y, 0.0), gap_steps=2.5) for s in speeds]
        variants += [dict(velocity=C.oblique_velocity(OBLIQUE_SPEED_RATIO * v_y, a), gap_steps=2.5) for a in angles]
        jobs.append(dict(scene=scene, monitor="impact", dt_factor=1.0, variants=variants))
    log(f"restitution: {len(runs)} models × {len(speeds)} speeds + {len(angles)} angles ({precision}) …")
    results = C.run_batch(precision, jobs, threads, log)
    chi = RR.mindlin_chi(nu)
    out_models = {}
    for (model, _m, _x), res in zip(runs, results):
        normal = [dict(v_over_vy=s, restitution=r.get("restitution"), contact_time=r.get("contact_time"),
                       status=r["status"], error=r.get("error")) for s, r in zip(speeds, res[:len(speeds)])]
        oblique = []
        for p1, a, r in zip(psi1, angles, res[len(speeds):]):
            row = dict(angle_deg=a, psi1_nominal=p1, status=r["status"], error=r.get("error"))
            if r["status"] == "completed":
                v_n = r["approach_speed"]
                row.update(restitution=r["restitution"],
                           psi1=float(RR.normalised_tangential_velocity(r["incident_contact_tangential_velocity"],
                                                                        v_n, FRICTION, nu)),
                           psi2=float(RR.normalised_tangential_velocity(r["rebound_contact_tangential_velocity"],
                                                                        v_n, FRICTION, nu)))
            oblique.append(row)
        out_models[model] = dict(normal=normal, oblique=oblique, dt=res[0].get("dt"))
    ratios = np.asarray(speeds)
    refs = dict(thornton_ning=RR.thornton_restitution(ratios).tolist(), johnson=RR.johnson_restitution(ratios).tolist(),
                kogut_etsion_elastic_unloading=RR.kogut_etsion_restitution(ratios, nu).tolist(),
                fe_fits={f: RR.fe_fit_restitution(ratios, e_star, nu, mat["yield_stress"], f).tolist()
                         for f in FE_FITS},
                chi=chi, no_slip_slope=RR.no_slip_tangential_ratio(chi),
                gross_sliding_psi2=[float(RR.gross_sliding_psi2(p, chi)) for p in psi1],
                exact_psi2=RR.exact_tangential_rebound(psi1, nu).tolist(),
                exact_curve=_exact_curve(max(psi1), nu))
    doc = dict(study="restitution", material=dict(mat, radius=RADIUS), yield_speed=v_y, speeds=list(speeds),
               friction=FRICTION, oblique_speed_ratio=OBLIQUE_SPEED_RATIO, psi1=list(psi1), references=refs,
               models=out_models, machine=C.machine(), elapsed_s=time.perf_counter() - t0)
    doc["elastoplastic_checks"] = _checks(doc) if "elastoplastic" in out_models else None
    doc["nfd_unloading"] = nfd_comparison(doc) if "elastoplastic" in out_models else None
    return doc


#: the finite-element restitution fits compared with (epdem.restitution_refs.fe_fit_restitution)
FE_FITS = ("jackson-green", "kogut-etsion")


def _normal_curve(doc, label) -> np.ndarray:
    return np.array([r["restitution"] if r["restitution"] is not None else np.nan
                     for r in doc["models"][label]["normal"]])


def nfd_comparison(doc) -> dict:
    """e of each elasto-plastic unloading law and of the finite-element fits at NFD_TABLE_SPEEDS, with
    the log-slopes over LOG_SLOPE_RANGES and the largest |e − e_FE| / e_FE (FE: the mean of the fits)."""
    sp = np.asarray(doc["speeds"])
    at = [int(np.argmin(np.abs(sp - s))) for s in NFD_TABLE_SPEEDS]
    curves = {label: _normal_curve(doc, label) for label in doc["models"] if label.split(":")[0] == "elastoplastic"}
    curves.update({f"FE {f}": np.asarray(doc["references"]["fe_fits"][f]) for f in FE_FITS})
    fe = np.mean([doc["references"]["fe_fits"][f] for f in FE_FITS], axis=0)
    out = dict(speeds=list(NFD_TABLE_SPEEDS), log_slope_ranges=[list(r) for r in LOG_SLOPE_RANGES], curves={})
    for label, e in curves.items():
        row = dict(restitution=[float(e[k]) for k in at],
                   log_slopes=[RR.log_slope(sp, e, lo, hi) for lo, hi in LOG_SLOPE_RANGES])
        if not label.startswith("FE"):
            row["relative_to_fe"] = [float(e[k] / fe[k] - 1.0) for k in at]
        out["curves"][label] = row
    return out


def nfd_table(doc) -> str:
    """Markdown table of nfd_comparison: e at the table speeds and the log-slopes."""
    cmp = doc["nfd_unloading"]
    heads = ["curve"] + [f"{s:g} v_Y" for s in cmp["speeds"]] + [f"slope {lo:g}–{hi:g}" for lo, hi in cmp["log_slope_ranges"]]
    rows = [[label] + row["restitution"] + row["log_slopes"] for label, row in cmp["curves"].items()]
    rows += [[f"{label} / FE − 1"] + row["relative_to_fe"] + ["", ""]
             for label, row in cmp["curves"].items() if "relative_to_fe" in row]
    return C.format_table(heads, rows)


def _exact_curve(psi1_max: float, nu: float) -> dict:
    """Ψ2 against Ψ1 of exact elastic theory (RR.exact_tangential_rebound), for the plot."""
    x = np.linspace(0.0, psi1_max, 41)
    return dict(psi1=x.tolist(), psi2=RR.exact_tangential_rebound(x, nu).tolist())


def _checks(doc) -> dict:
    """The elasto-plastic curve: 1 below yield, falling above it, and where it sits between
    the references (ratio to Thornton–Ning and to the Kogut–Etsion estimate above v_Y)."""
    sp = np.asarray(doc["speeds"])
    e = np.array([r["restitution"] if r["restitution"] is not None else np.nan
                  for r in doc["models"]["elastoplastic"]["normal"]])
    below, above = sp < 1.0, sp > 1.0
    return dict(max_deviation_from_1_below_yield=float(np.nanmax(np.abs(e[below] - 1.0))),
                falls_above_yield=bool(np.all(np.diff(e[above]) < 0)),
                ratio_to_thornton_ning=(e[above] / np.asarray(doc["references"]["thornton_ning"])[above]).tolist(),
                ratio_to_kogut_etsion=(e[above] / np.asarray(
                    doc["references"]["kogut_etsion_elastic_unloading"])[above]).tolist(),
                speeds_above_yield=sp[above].tolist())


def tables(doc: dict) -> str:
    models = list(doc["models"])
    refs = doc["references"]
    rows = []
    for k, s in enumerate(doc["speeds"]):
        rows.append([s] + [doc["models"][m]["normal"][k]["restitution"] for m in models]
                    + [refs["fe_fits"][f][k] for f in FE_FITS]
                    + [refs["thornton_ning"][k], refs["johnson"][k], refs["kogut_etsion_elastic_unloading"][k]])
    normal = C.format_table(["v/v_Y"] + models + [f"FE {f}" for f in FE_FITS]
                            + ["Thornton–Ning", "Johnson", "KE + el. unloading"], rows)
    rows = []
    for k, p1 in enumerate(doc["psi1"]):
        rows.append([doc["models"][models[0]]["oblique"][k]["angle_deg"]]
                    + [doc["models"][m]["oblique"][k].get("psi1") for m in models[:1]]
                    + [doc["models"][m]["oblique"][k].get("psi2") for m in models]
                    + [refs["exact_psi2"][k], refs["no_slip_slope"] * p1, refs["gross_sliding_psi2"][k]])
    oblique = C.format_table(["angle [°]", "Ψ1"] + [f"Ψ2 {m}" for m in models]
                             + ["Ψ2 exact (MDR, elastic)", "no-slip slope × Ψ1", "gross sliding Ψ1 − 4χ"], rows)
    text = (f"v_Y = {doc['yield_speed']:.4g} m/s (R = {RADIUS * 1e3:g} mm aluminium on a rigid plane)\n\n" + normal
            + f"\n\nOblique impacts at {doc['oblique_speed_ratio']:g} v_Y, μ = {doc['friction']}: "
              f"χ = {refs['chi']:.4f}, no-slip slope Ψ2/Ψ1 = {refs['no_slip_slope']:.4f}\n\n" + oblique)
    ch = doc.get("elastoplastic_checks")
    if ch:
        text += (f"\n\nelastoplastic: max |e − 1| below v_Y = {ch['max_deviation_from_1_below_yield']:.2e}; "
                 f"falls with speed above v_Y: {'yes' if ch['falls_above_yield'] else 'NO'}; "
                 f"e / Thornton–Ning = {min(ch['ratio_to_thornton_ning']):.3f}–{max(ch['ratio_to_thornton_ning']):.3f}; "
                 f"e / KE estimate = {min(ch['ratio_to_kogut_etsion']):.3f}–{max(ch['ratio_to_kogut_etsion']):.3f}")
    if doc.get("nfd_unloading"):
        text += "\n\nNFD unloading laws against the finite-element fits:\n\n" + nfd_table(doc)
    return text


def _material_constants(doc) -> tuple:
    """(E*, ν, σ_Y) of the study's sphere on its rigid plane, from the document's material."""
    mat = doc["material"]
    body = M.Material(youngs_modulus=mat["youngs_modulus"], poisson_ratio=mat["poisson_ratio"])
    return M.effective_modulus(body, None), mat["poisson_ratio"], mat["yield_stress"]


def plot(doc: dict, out: Path, log=print) -> list:
    plt = C.pyplot(log)
    if plt is None:
        return []
    out.mkdir(parents=True, exist_ok=True)
    sp = np.asarray(doc["speeds"])
    fine = np.geomspace(sp.min(), sp.max(), 400)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m, d in doc["models"].items():
        e = [r["restitution"] for r in d["normal"]]
        law = m.split(":")[1] if ":" in m else M.DEFAULT_NORMAL_UNLOADING
        name = f"elastoplastic ({law} unloading)" if m.split(":")[0] == "elastoplastic" else m
        ax.semilogx(sp, e, "o-", ms=4, label=f"epdem {name}")
    e_star, nu, sigma_y = _material_constants(doc)
    for f, mark in zip(FE_FITS, ("s", "D")):
        ax.semilogx(fine, RR.fe_fit_restitution(fine, e_star, nu, sigma_y, f), "-", color="tab:red", lw=0.8)
        ax.semilogx(sp[sp >= 1.0], np.asarray(doc["references"]["fe_fits"][f])[sp >= 1.0], mark, color="tab:red",
                    mfc="none", ms=6, label=f"FE fits: {f} loading + Jackson–Chusoipin–Green residual (JGM 2010)")
    ax.semilogx(fine, RR.thornton_restitution(fine), "k--", label="Thornton (1997) = Thornton–Ning (1998)")
    ax.semilogx(fine, RR.johnson_restitution(fine), "k:", label="Johnson, fully plastic: 2.27 (v/v_Y)^(-1/4)")
    ax.semilogx(fine, RR.kogut_etsion_restitution(fine, doc["material"]["poisson_ratio"]), "-.", color="grey",
                label="Kogut–Etsion loading + elastic unloading")
    ax.axvline(1.0, color="grey", lw=0.6)
    ax.set_xlabel("impact speed v / v_Y  (v_Y = %.3g mm/s)" % (doc["yield_speed"] * 1e3))
    ax.set_ylabel("coefficient of restitution e")
    ax.set_ylim(0.3, 1.05)
    ax.set_title("Normal impact of an aluminium sphere (R = 5 mm) on a rigid plane", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    p1 = out / "restitution.png"
    fig.savefig(p1, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    refs = doc["references"]
    for m, d in doc["models"].items():
        pts = [(r["psi1"], r["psi2"]) for r in d["oblique"] if r.get("psi1") is not None]
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, "o-", ms=4, label=f"epdem {m}")
    x = np.linspace(0, max(doc["psi1"]), 200)
    ax.plot(refs["exact_curve"]["psi1"], refs["exact_curve"]["psi2"], "k-", lw=1.5,
            label="exact elastic: Hertz + Mindlin–Deresiewicz (MDR)")
    ax.plot(x, RR.gross_sliding_psi2(x, refs["chi"]), "k--", label="gross sliding: Ψ2 = Ψ1 − 4χ (Ψ1 ≥ 4χ − 1)")
    xs = x[x <= 1.0]
    ax.plot(xs, refs["no_slip_slope"] * xs, "k:", lw=2, label=f"Mindlin no-slip limit: Ψ2 = {refs['no_slip_slope']:.3f} Ψ1")
    ax.axhline(0.0, color="grey", lw=0.6)
    ax.set_xlabel("Ψ1 = 2(1−ν)/((2−ν)μ) · V_t/V_n  (incident)")
    ax.set_ylabel("Ψ2 = 2(1−ν)/((2−ν)μ) · V_t'/V_n  (rebound)")
    ax.set_title(f"Oblique impacts at {doc['oblique_speed_ratio']:g} v_Y, μ = {doc['friction']}, "
                 f"χ = {refs['chi']:.3f} (contact-point velocities)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    p2 = out / "tangential-rebound.png"
    fig.savefig(p2, dpi=110)
    plt.close(fig)
    return [p1, p2]


def command(args) -> int:
    from epdem.kernels.model_names import MODEL_NAMES
    models = C.parse_list(args.models, "--models", allowed=MODEL_NAMES)
    precision = C.parse_list(args.precision, "--precision", allowed=("f32", "f64"))
    out = Path(args.out)
    docs = {p: run(models, p, threads=args.threads) for p in precision}
    doc = docs[precision[0]] if len(docs) == 1 else dict(study="restitution", by_precision=docs)
    C.write_json(out / "restitution.json", doc)
    for p, d in docs.items():
        print(f"[{p}]\n" + tables(d))
        for f in plot(d, out if len(docs) == 1 else out / p):
            print(f"plot: {f}")
    print(f"wrote {out / 'restitution.json'}")
    return 0
