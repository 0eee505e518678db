"""DEM oblique impacts of an elastic sphere on a rigid flat against exact theory: the rebound Ψ2
against the incidence Ψ1 (Maw, Barber & Fawcett 1976) of Hertz + Cattaneo–Mindlin–Deresiewicz by
the method of dimensionality reduction (epdem.restitution_refs.exact_tangential_rebound, checked
against tests/mdr_reference.py in tests/laws/test_mdr_reference.py), through the same engine runs as
`epdem study restitution` (the paper's aluminium, R = 5 mm, μ = 0.3, the automatic time step)."""
import pytest

from epdem import restitution_refs as RR
from epdem.studies import restitution

NU = 0.3
CHI = RR.mindlin_chi(NU)
PSI1 = (0.1, 0.3, 0.6, 1.0, 1.5, 2.0, 3.0, 4.0 * CHI)  # the sticking, micro-slip and sliding regimes


@pytest.fixture(scope="module")
def elastic_impacts():
    return restitution.run(models=("elastic",), speeds=(1.0,), psi1=PSI1, threads=1, log=lambda *a: None)


def rebound_errors(doc, label):
    """|Ψ2 − Ψ2 exact| / Ψ1 per Ψ1 for one run of the study."""
    errors = {}
    for psi1, row, psi2_exact in zip(PSI1, doc["models"][label]["oblique"], doc["references"]["exact_psi2"]):
        assert row["status"] == "completed", row.get("error")
        assert row["psi1"] == pytest.approx(psi1, rel=1e-9)
        errors[psi1] = abs(row["psi2"] - psi2_exact) / psi1
    return errors


def test_elastic_rebound_follows_exact_theory(elastic_impacts):
    """Ψ2/Ψ1 within 0.05 of exact theory from Ψ1 = 0.1 to 4χ (measured: 0.029 at Ψ1 = 0.1, where the
    contact sticks and the rebound is small; ≤ 0.005 from Ψ1 = 1 on). The study also runs the TFD
    with Algorithm 3.1's branches (`elastic:algorithm-3.1`): its errors are printed beside."""
    for label in elastic_impacts["models"]:
        errors = rebound_errors(elastic_impacts, label)
        print(f"\n{label}: |Ψ2 − Ψ2 exact|/Ψ1 per Ψ1 { {p: round(e, 4) for p, e in errors.items()} }")
    assert max(rebound_errors(elastic_impacts, "elastic").values()) <= 0.05
