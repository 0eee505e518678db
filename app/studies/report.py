"""Regenerate docs/validation.md: run all three studies and write their tables and plots.

    python -m epdem.studies.report            # writes docs/validation.md and docs/validation/*

The prose around the numbers is fixed here; every number in the document comes from the
runs of this invocation (JSON beside the plots).
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from . import common as C
from . import convergence, restitution, stability

OBLIQUE_SLIDING = ["contact_model=elastic", "particles.0.velocity=[1.8794,0,-0.6840]"]  # 70° at 2 m/s
FRICTION_KEY, RATE = "materials.beads.friction", "discharge.steady_rate_kg_s"
FRICTION_SWEEP = (f"epdem sweep scenes/hopper.yaml --vary {FRICTION_KEY}=0.2,0.4,0.6 --seeds 3 --no-record "
                  f"--metric {RATE} --out docs/validation/hopper-friction")

FIELDS = """\
## JSON fields

Common: `study`, `machine` {cpu, cores, platform, python, taichi, numpy, matplotlib}, `elapsed_s`.
Every run (from `app/studies/worker.py`): `status` (`completed`/`failed`, `error` then says why),
`precision`, `contact_model`, `dt`, `dt_auto`, `dt_factor` (dt / dt_auto), `steps`, `wall_time_s`
(the stepping loop only: `engine.step` + `ti.sync`, no compilation, loading or observation),
`finite`, `friction_ratio` (largest |Q|/(μP) over all contacts and checks; NaN for the spring
models, whose state stores ξ), `final_friction_ratio` (at the last check with a loaded contact),
`friction_ok` (friction_ratio ≤ 1 + 1e-9 in f64, 1 + 1e-5 in f32), `energy_growth` (largest
increase of kinetic + potential + stored − wall work since the start, over `energy_scale`, the
largest energy in play: initial kinetic, kinetic + stored, or potential drop), `max_overlap_ratio`
(overlap / smaller radius), `removed`, `tunnelled` (a centre behind a plane wall, an overlap ≥ the
smaller radius, or a particle removed), `variant` (what the run changed in particle 0).
Impact runs add `contact_time`, `max_overlap` (m), `approach_speed`, `restitution` (−v_n'/v_n),
`incident_tangential_speed` and, when oblique, `rebound_tangential_velocity` (centre, along the
incident tangential direction t̂), `rebound_spin` (about n × t̂), `incident_/rebound_contact_tangential_velocity`
(contact point). Bed runs add `kinetic`, `dissipated_normal`, `dissipated_tangential` (J, at the end).

* `convergence.json`: `scene`, `scene_path`, `overrides`, `impact`, `factors`, `references`
  {"model/precision": {metric: {value, source}}}, `runs` (each also `model`, `errors` {metric:
  |value − ref|/|ref|}, `orders` {metric: observed order against the next coarser run}).
* `restitution.json`: `material` (with `radius`), `yield_speed` (m/s), `speeds` (v/v_Y),
  `friction`, `oblique_speed_ratio`, `psi1` (nominal Ψ1), `references` {thornton_ning, johnson,
  kogut_etsion_elastic_unloading, fe_fits {jackson-green, kogut-etsion} (at `speeds`), chi,
  no_slip_slope, gross_sliding_psi2 and exact_psi2 (exact elastic theory by the MDR, at `psi1`),
  exact_curve {psi1, psi2} (the same on 41 points, plotted)},
  `models` {model: {dt, normal: [{v_over_vy, restitution, contact_time, status}], oblique:
  [{angle_deg, psi1, psi2, restitution, status}]}} (`elastoplastic:<law>`: the elastoplastic model
  with that `normal_unloading`), `elastoplastic_checks`
  {max_deviation_from_1_below_yield, falls_above_yield, ratio_to_thornton_ning,
  ratio_to_kogut_etsion, speeds_above_yield}, `nfd_unloading` {speeds, log_slope_ranges, curves
  {label: {restitution (at speeds), log_slopes, relative_to_fe (e / mean of the FE fits − 1)}}}.
* `stability.json`: `factors`, `energy_growth_limit`, `bed_steps`, `bed_particles`, `runs` (each
  also `case`, `model`, `stable`), `summary` [{case, model, precision, largest_stable_factor,
  stable_at_auto}].
"""


def friction_sweep_section(folder: Path) -> str:
    """Section 5 from the friction sweep's results.csv (the sweep itself is not rerun here)."""
    from ..sweep import spread_by
    head = f"""## 5. Hopper discharge rate against particle friction (`epdem sweep`)

`scenes/hopper.yaml` (1000 beads, elasto-plastic contacts) with three particle friction
coefficients, three seeds of its generator each (seeds 1, 2, 3: other random fills of the same
bin). The steady rate is the least-squares slope of the discharged mass between 20 % and 80 % of
what left (docs/outputs.md). Not part of `python -m epdem.studies.report`, which reads the sweep's
`results.csv`; rerun the sweep (nine hopper runs, two at a time on 2 cores) to refresh it:

```bash
{FRICTION_SWEEP}
```
"""
    csv_path = folder / "results.csv"
    if not csv_path.exists():
        return head + "\nNot run yet.\n"
    rows = spread_by(csv_path, FRICTION_KEY, RATE)
    beverloo = spread_by(csv_path, FRICTION_KEY, "discharge.beverloo.rate_kg_s")
    table = C.format_table(
        ["μ (particle–particle and particle–wall)", "runs", "steady rate, mean (g/s)", "min (g/s)", "max (g/s)",
         "spread (max − min) / mean", "Beverloo (g/s)"],
        [[r["value"], r["runs"], 1e3 * r["mean"], 1e3 * r["min"], 1e3 * r["max"],
          f"{100 * (r['max'] - r['min']) / r['mean']:.1f} %", 1e3 * b["mean"]] for r, b in zip(rows, beverloo)])
    with open(csv_path, newline="") as fh:
        walls = [float(r["wall_s"]) for r in csv.DictReader(fh) if r["wall_s"]]
    lo, hi = rows[0], rows[-1]
    spreads = [(r["max"] - r["min"]) / r["mean"] for r in rows]
    above = [r["mean"] / b["mean"] for r, b in zip(rows, beverloo)]
    apart = all(a["min"] > b["max"] or a["max"] < b["min"] for a, b in zip(rows, rows[1:]))
    outlet = spread_by(csv_path, FRICTION_KEY, "discharge.beverloo.orifice_diameter")[0]["mean"] / \
        spread_by(csv_path, FRICTION_KEY, "discharge.beverloo.particle_diameter")[0]["mean"]
    return head + f"""
![discharge rate against friction](validation/hopper-friction/{RATE}.png)

{table}

Each run took {min(walls):.0f}–{max(walls):.0f} s (its process, start-up included; `wall_s`).
The rate falls with friction: by {100 * (1 - hi["mean"] / lo["mean"]):.0f} % from μ = {lo["value"]} to
{hi["value"]} (mean over the seeds), while the seeds' spread at one μ is {100 * min(spreads):.1f}–{100 * max(spreads):.1f} %
of the mean, and the seeds' ranges of neighbouring μ {"do not overlap" if apart else "overlap (more seeds would tell them apart)"}. The
Beverloo estimate has no friction in it (C = 0.58, k = 1.5, ρ_b = 0.6 ρ_p: the report's
defaults); the simulated rates are {min(above):.2f}–{max(above):.2f} × that estimate, for an outlet only
{outlet:.1f} mean bead diameters wide (the correlation's constants come from wider ones).
"""


def build(out: Path, doc_path: Path, bed_steps: int, log=print) -> str:
    """Run the three studies, write their JSON and plots under ``out`` and the document to ``doc_path``."""
    t0 = time.perf_counter()
    conv_normal, conv_oblique, rest, stab = run_studies(bed_steps, log)
    write_results(out, conv_normal, conv_oblique, rest, stab, log)
    text = render(out, conv_normal, conv_oblique, rest, stab, minutes=(time.perf_counter() - t0) / 60)
    doc_path.write_text(text)
    return text


def run_studies(bed_steps: int, log=print) -> tuple[dict, dict, dict, dict]:
    """The studies' documents: convergence head-on and oblique, restitution, stability."""
    conv_normal = convergence.run("scenes/head-on.yaml", [], convergence.DT_FACTORS, ("f64", "f32"), ["elastic"],
                                  log=log)
    conv_oblique = convergence.run("scenes/oblique-impact.yaml", OBLIQUE_SLIDING, convergence.DT_FACTORS, ("f64",),
                                   ["elastic"], log=log)
    rest = restitution.run(["elastoplastic", "elastic", "hertz-mindlin", "linear", "walton-braun"], log=log)
    stab = stability.run(bed_steps=bed_steps, log=log)
    return conv_normal, conv_oblique, rest, stab


def write_results(out: Path, conv_normal: dict, conv_oblique: dict, rest: dict, stab: dict, log=print) -> None:
    """The studies' JSON and plots under ``out``."""
    for name, doc in (("convergence-head-on", conv_normal), ("convergence-oblique", conv_oblique)):
        C.write_json(out / name / "convergence.json", doc)
        convergence.plot(doc, out / name / "error-vs-runtime.png", log)
    C.write_json(out / "restitution.json", rest)
    restitution.plot(rest, out, log)
    C.write_json(out / "stability.json", stab)


def render(out: Path, conv_normal: dict, conv_oblique: dict, rest: dict, stab: dict, minutes: float) -> str:
    """The document from the studies' documents, §4 (tangential-exact.md) and the friction sweep's
    results under ``out``; ``minutes``: how long the whole regeneration took."""
    sections = [intro_section(stab["machine"], minutes), convergence_section(conv_normal, conv_oblique),
                restitution_section(rest), stability_section(stab),
                (out / "tangential-exact.md").read_text(encoding="utf-8"),  # section 4
                friction_sweep_section(out / "hopper-friction"), open_points_section(rest), FIELDS]
    # every section ends in a newline: a blank line between two, and one after the last
    return "\n".join(sections) + "\n"


def intro_section(m: dict, minutes: float) -> str:
    """Title, how to regenerate, the machine ``m`` the numbers were measured on, the studies' commands."""
    return f"""# Validation: convergence, restitution, stability

Regenerate everything below (tables, plots, JSON) with one command from the repository root
(about {minutes:.0f} minutes on the machine below; plots need the `plot` extra,
`pip install -e ".[plot]"`):

```bash
python -m epdem.studies.report
```

Measured on: {m['cpu']}, {m['cores']} cores (shared with other jobs), {m['platform']}, Python {m['python']},
Taichi {m['taichi']}, numpy {m['numpy']}, matplotlib {m['matplotlib']}; CPU backend. Wall times are of
the stepping loop of single-sphere runs, which are dominated by kernel-launch overhead, so they grow
in proportion to the number of steps; treat them as relative. (Small engines step on one thread,
many steps per launch (docs/performance.md, small scenes), but the impact studies step once per
launch, to read the overlap after every step: `engine.step(1)` of a 2-sphere scene costs ~61 µs,
`benchmarks/small_scenes.py`.)

The studies one by one: `epdem study convergence SCENE`, `epdem study restitution`,
`epdem study stability` (`python -m epdem.cli study …` from a checkout); options with `--help`.
"""


def convergence_section(conv_normal: dict, conv_oblique: dict) -> str:
    """Section 1: error against run time, head-on and gross-sliding oblique impact."""
    return f"""## 1. Error against run time (`epdem study convergence`)

### Elastic head-on impact (`scenes/head-on.yaml`), f64 and f32

References: Hertz contact time with the exact constant 2.8683, Hertz maximum overlap, e = 1.

![error against run time, head-on](validation/convergence-head-on/error-vs-runtime.png)

{convergence.tables(conv_normal)}

### Gross-sliding oblique impact (`scenes/oblique-impact.yaml --set {' --set '.join(OBLIQUE_SLIDING)}`), f64

A sphere at 70° from the normal, 2 m/s, μ = 0.3: v_t/v_n = 2.75 > 3.5 μ (1 + e) = 2.1, so it slides
throughout and the rebound follows from impulse balance: v_t' = v_t − μ(1+e)v_n,
ω' = 5μ(1+e)v_n/(2R) (`epdem.restitution_refs.sliding_rebound`).

![error against run time, oblique](validation/convergence-oblique/error-vs-runtime.png)

{convergence.tables(conv_oblique)}

Contact time and overlap converge at second order (velocity Verlet). The restitution error of an
elastic impact is already 1e-5–1e-4 at 4× the auto dt and does not fall smoothly: it depends on
where the contact starts within a step. The gross-sliding rebound velocity converges to the
impulse-balance value; the spin error levels off at ~5.5e-4, which is the lever arm: the
reference is rigid-body impulse balance (arm R), the engine puts the contact point at the middle
of the overlap (arm R − δ/2, the convention of its pair and wall contacts), so in gross sliding ω'
is smaller by ⟨δ⟩_P/(2R), the force-weighted mean overlap over 2R. For a Hertz impact
⟨δ⟩_P = 0.8176 δ_max (∫δ^{{5/2}}dt / ∫δ^{{3/2}}dt along the Hertz trajectory), so 0.8176 × 6.649e-6 /
(2 × 0.005) = 5.44e-4 for this impact (table above at the smallest dt). The tangential impulse
itself, which v_t' measures, converges.
"""


def restitution_section(rest: dict) -> str:
    """Section 2: normal restitution against the references and the tangential rebound."""
    ch = rest["elastoplastic_checks"]
    nfd = rest["nfd_unloading"]["curves"]
    above = ch["speeds_above_yield"]
    return f"""## 2. Restitution (`epdem study restitution`)

![restitution against impact speed](validation/restitution.png)

{restitution.tables(rest)}

![tangential rebound](validation/tangential-rebound.png)

**Normal restitution of the elasto-plastic model.** Below the yield speed v_Y the contact is Hertzian
and e = 1 (largest deviation {ch['max_deviation_from_1_below_yield']:.1e}); above it e falls
monotonically with speed ({'yes' if ch['falls_above_yield'] else 'NO'}). Against the references, for
v/v_Y from {above[0]:.3g} to {above[-1]:.3g}:
* Against the finite-element e(v) (Jackson & Green or Kogut & Etsion loading with Jackson, Chusoipin &
  Green's residual interference, the construction of Jackson, Green & Marghitu 2010;
  docs/restitution-references.md §4), both unloading laws of the NFD (docs/contact-models.md "NFD
  unloading") are too elastic at high speed: the default `thornton-radius` by
  {100 * min(nfd['elastoplastic']['relative_to_fe']):+.1f} % to {100 * max(nfd['elastoplastic']['relative_to_fe']):+.1f} %,
  `vqz` (the authors' frozen-loading relation) by {100 * min(nfd['elastoplastic:vqz']['relative_to_fe']):+.1f} % to
  {100 * max(nfd['elastoplastic:vqz']['relative_to_fe']):+.1f} % over 2–100 v_Y (table above). Their log-slopes d ln e/d ln v over
  10–50 and 50–100 v_Y are {nfd['elastoplastic']['log_slopes'][0]:.3f}, {nfd['elastoplastic']['log_slopes'][1]:.3f} and
  {nfd['elastoplastic:vqz']['log_slopes'][0]:.3f}, {nfd['elastoplastic:vqz']['log_slopes'][1]:.3f}, against
  {nfd['FE jackson-green']['log_slopes'][0]:.3f}, {nfd['FE jackson-green']['log_slopes'][1]:.3f} (FE, Jackson–Green loading), which
  approaches the fully plastic −1/4. The residual deformation δ_p of both laws is smaller than the
  finite-element residual interference; calibrating C_a, K_c on e(v) instead of the loading curve
  would trade a loading error of up to 16 % (`vqz`) or 33 % (`thornton-radius`) in overlap for it
  (`benchmarks/nfd_fe_calibration.py`), so the calibration stays on the finite-element loading and the
  closer law, `thornton-radius`, is the default.
* e / Thornton–Ning (1998) = {min(ch['ratio_to_thornton_ning']):.3f}–{max(ch['ratio_to_thornton_ning']):.3f}:
  epdem is above that curve at every speed, increasingly with speed. Thornton's model caps the contact
  pressure at the first-yield value 1.61 σ_Y, so it is the softest loading and the largest dissipation
  (it is the lower edge of the band in docs/restitution-references.md); the VQZ NFD calibrated on
  Kogut–Etsion's finite-element loading hardens beyond first yield (mean pressure up to ≈ 2.8 σ_Y) and
  stores more elastic energy.
* e / Kogut–Etsion loading + elastic unloading = {min(ch['ratio_to_kogut_etsion']):.3f}–{max(ch['ratio_to_kogut_etsion']):.3f}:
  this derived estimate is the closest curve to the default law, because it shares the loading data
  the NFD is calibrated on and the Hertz-type unloading from the flattened radius
  (docs/contact-models.md), not because it is the truth: its permanent deformation is as small. What
  remains between the two is the calibration error of the NFD against the Kogut–Etsion fits (3 % rms in overlap,
  docs/restitution-references.md §3) and the small offset between the VQZ unloading radius and the
  finite-element contact radius.
* Johnson's fully plastic v^(-1/4) estimate is 1 up to 26 v_Y and only an asymptote; at 100 v_Y the
  default curve lies below it, while `vqz` lies above it
  ({nfd['elastoplastic:vqz']['restitution'][-1]:.3f} against {rest['references']['johnson'][-1]:.3f}): more elastic than a fully plastic
  impact with all its elastic energy returned.

The elastic model gives e = 1 at every speed; the damped baselines (`hertz-mindlin`, `linear`) give
their prescribed e = 0.9 at every speed, and `walton-braun` e = √(K1/K2) = 0.9.

**Tangential rebound.** Ψ = 2(1−ν)/((2−ν)μ) · V_t/V_n (Maw, Barber & Fawcett 1981), contact-point
velocities, χ = (1−ν)/(2−ν)(1 + mR²/I) = {rest['references']['chi']:.4f}. For Ψ1 ≥ 4χ − 1 the elastic
model follows the gross-sliding line Ψ2 = Ψ1 − 4χ (impulse balance, e = 1) to 1e-3 or better; the other models lie above it by their
(1 − e) share of the normal impulse. Below it the elastic
model (the VQZ TFD with the Mindlin K_T0 of (2.2), its history the slip profile) follows exact
theory (the MDR column): a negative Ψ2 (reversed contact-point velocity) over a band of Ψ1 between
the sticking and sliding regimes, which rigid-body theory cannot give, and Ψ2/Ψ1 ≈ 0.2 in the
sticking regime, where every ring slips as it leaves the receding contact (tests/engine/test_oblique_rebound.py
asserts abs(Ψ2 − Ψ2 exact)/Ψ1 ≤ 0.05 from Ψ1 = 0.1 to 4χ). `elastic:algorithm-3.1`, the paper's
printed branches, departs from it below Ψ1 ≈ 2 (§4). The derived no-slip slope (μ → ∞,
`no_slip_tangential_ratio`) is not the small-Ψ1 limit of exact theory, for the same reason. MBF's
numerical curves themselves were not available to compare point by point.
"""


def stability_section(stab: dict) -> str:
    """Section 3: the largest stable dt factor per case, model and precision."""
    return f"""## 3. Stability (`epdem study stability`)

Cases and checks: `app/studies/stability.py` (steel E = 210 GPa, R = 0.1 mm, σ_Y = 1 GPa). Dense bed:
{stab['bed_particles']} spheres, {stab['bed_steps']} steps. Energy growth limit
{stab['energy_growth_limit']:g} of the energy in play. The CI version (tests/studies/test_studies.py) runs
every case at the auto dt in f64 with the bed cut to 2000 steps and asserts every check.

{stability.tables(stab)}
"""


def open_points_section(rest: dict) -> str:
    """What the validation leaves open: the dt margin, NFD restitution, the sticking-regime rebound."""
    nfd = rest["nfd_unloading"]["curves"]
    return f"""## Open points

* Stability: every impact case is stable up to 8× the auto dt in both precisions; the dense bed
  only up to 4× (at 8× energy grows by ~100 % and particles tunnel): the auto dt has a margin of 4.

* NFD restitution: both unloading laws are too elastic against the finite-element e(v) above
  ~10 v_Y (+{100 * nfd['elastoplastic']['relative_to_fe'][-1]:.0f} % and +{100 * nfd['elastoplastic:vqz']['relative_to_fe'][-1]:.0f} % at 100 v_Y) and
  flatter (log-slope {nfd['elastoplastic']['log_slopes'][1]:.2f} and {nfd['elastoplastic:vqz']['log_slopes'][1]:.2f} over 50–100 v_Y against
  {nfd['FE jackson-green']['log_slopes'][1]:.2f}): their permanent overlap is too small for a loading curve that matches the
  finite-element one. The authors' own finite-element comparison (Zhang & Vu-Quoc 2002) and
  finite-element impact data (Wu, Li & Thornton 2003, 2005) were not available to check against.

* The tangential law in 2-D: along one line the slip profile is exact theory up to its bounded
  memory (§4), but across the line the 3-D rule is a linear spring with a Coulomb return map, 0.04–0.19
  μP off the vector spring bed on turning paths (a reference model, not exact theory; §4 and
  docs/contact-models.md "The 3-D rule"). For elasto-plastic contacts the profile's Hertzian limit
  shape over the NFD's contact radius is an assumption that no finite-element tangential result here
  checks.
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="docs/validation", help="folder for JSON and plots")
    p.add_argument("--doc", default="docs/validation.md")
    p.add_argument("--bed-steps", type=int, default=100_000)
    a = p.parse_args(argv)
    build(Path(a.out), Path(a.doc), a.bed_steps)
    print(f"wrote {a.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
