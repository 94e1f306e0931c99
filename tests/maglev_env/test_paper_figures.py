"""The paper's figures (``agents.evaluation.paper_figures``, ``maglev reproduce``): the numbers in their CSV files
against independent references — the closed-form beam frequencies of docs/model.md §3 for Table 1, and the
coupled model integrated by scipy (``tests/reference/ode_reference.py``) for the 150 km/h example of
Figs. 3 and 5 — and the report's shape.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from agents.evaluation import paper_figures as pf
from maglev_env.params import load_guideway, load_vehicle
from tests.reference import ode_reference as ode

G_REPORT = 9.80665  # the figures give accelerations in standard g (docs/model.md §7)


def _closed_form_omegas(n: int) -> np.ndarray:
    """The two-span beam's first n circular frequencies (rad/s), docs/model.md §3: antisymmetric
    (k pi / L)^2 sqrt(EI/m), symmetric (lambda pi / L)^2 sqrt(EI/m) with tan(lambda pi) = tanh(lambda pi)."""
    gw = load_guideway()
    c = math.sqrt(gw.flexural_rigidity_Nm2 / gw.mass_per_length_kg_m) * (math.pi / gw.span_length_m) ** 2
    anti = [k * k * c for k in range(1, n + 1)]
    sym = [brentq(lambda lam: math.tan(lam * math.pi) - math.tanh(lam * math.pi), k + 0.01, k + 0.49) ** 2 * c
           for k in range(1, n + 1)]
    return np.sort(np.array(anti + sym))[:n]


def _read_csv(path) -> dict[str, np.ndarray]:
    with open(path, encoding="utf-8") as handle:
        names = handle.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, j] for j, name in enumerate(names)}


def test_table1_csv_matches_the_closed_form(tmp_path):
    findings = pf.table1_periods(tmp_path, pf.paper_case())
    table = _read_csv(tmp_path / "table1_periods.csv")
    omega = _closed_form_omegas(12)
    np.testing.assert_allclose(table["omega_rad_s"], omega, rtol=1e-6)
    np.testing.assert_allclose(table["period_s"], 2 * np.pi / omega, rtol=1e-6)
    # the paper's Table 1 (with EI = 1.33e10 N m^2): T1 = 0.40 s, T2 = 0.26 s
    assert table["period_s"][0] == pytest.approx(0.40, abs=0.005)
    assert table["period_s"][1] == pytest.approx(0.26, abs=0.005)
    assert findings[0].reproduced


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """Figs. 3-6 of a Z-N sweep on the example speed only (the figure functions, as reproduce calls them)."""
    out = tmp_path_factory.mktemp("figs")
    case = pf.paper_case()
    sweep = pf.zn_sweep(case, speeds_kmh=(pf.EXAMPLE_SPEED_KMH,))
    runs = pf.example_runs(case, sweep)
    findings = (pf.fig3_error_at_kcr(out, runs) + pf.fig5_carriage_acc(out, runs)
                + pf.fig6_departure_midspan_acc(out, runs))
    return out, sweep, findings


@pytest.mark.parametrize("vehicle", pf.VEHICLES)
def test_fig3_and_fig5_csv_match_the_ode_reference(example, vehicle):
    out, sweep, _ = example
    k_cr = sweep.by[(vehicle, pf.EXAMPLE_SPEED_KMH)].K_cr
    fig3 = _read_csv(out / "fig3_error_at_kcr.csv")
    fig5 = _read_csv(out / "fig5_carriage_acc.csv")
    t = fig3[f"t_{vehicle}"]
    np.testing.assert_array_equal(t, fig5[f"t_{vehicle}"])
    plant = ode.make_plant(load_vehicle(vehicle), load_guideway(), (k_cr, 0.0, 0.0), pf.EXAMPLE_SPEED_KMH / 3.6)
    sol = ode.integrate(plant, t[::10])
    gamma = sol.state[:, 2 * plant.n + 4]
    e_ref = plant.gamma0 - gamma
    e = fig3[f"e_{vehicle}"][::10]
    # the figure's flux error follows the reference within 0.2% of its range (measured 1.4e-4 for MG-1)
    assert np.abs(e - e_ref).max() <= 2e-3 * np.ptp(e_ref)
    _, a2 = sol.accelerations()
    acc_g = fig5[f"y2_acc_{vehicle}"][::10]
    # and the carriage acceleration in g within 0.2% of its peak (measured 4e-5 for MG-1)
    assert np.abs(acc_g - a2 / G_REPORT).max() <= 2e-3 * np.abs(a2 / G_REPORT).max()
    assert np.abs(acc_g).max() == pytest.approx(np.abs(a2).max() / G_REPORT, rel=2e-3)


def test_fig6_finding_5_gap_barely_matters(example):
    out, _, findings = example
    (finding,) = findings
    assert finding.claim.startswith("5.") and finding.reproduced
    fig6 = _read_csv(out / "fig6_departure_midspan_acc.csv")
    peaks = [np.abs(fig6[f"mid2_acc_{v}"]).max() for v in pf.VEHICLES]
    assert peaks[0] > 0.0 and abs(peaks[0] - peaks[1]) / peaks[0] < 0.05


@pytest.mark.slow
def test_reproduce_writes_every_figure_and_the_report(tmp_path):
    pf.reproduce(tmp_path)
    for name in pf.FIGURES:
        assert (tmp_path / f"{name}.png").is_file() and (tmp_path / f"{name}.csv").is_file()
    findings = json.loads((tmp_path / "findings.json").read_text())
    assert [f["finding"].split(".")[0] for f in findings] == ["1", "2a", "2b", "3", "4", "5", "6"]
    # Fig. 7's critical speeds are the Z-N search's (and K_cr(MG-1) > K_cr(MG-2) where both exist)
    fig7 = _read_csv(tmp_path / "fig7_kcr_tcr.csv")
    np.testing.assert_array_equal(fig7["speed_kmh"], np.array(pf.SPEEDS_KMH, dtype=float))
    both = np.isfinite(fig7["K_cr_MG-1"]) & np.isfinite(fig7["K_cr_MG-2"])
    assert both.sum() >= 10 and np.all(fig7["K_cr_MG-1"][both] > fig7["K_cr_MG-2"][both])
    np.testing.assert_allclose(fig7["L_over_v"], 35.0 / (fig7["speed_kmh"] / 3.6), rtol=1e-7)
    report = (tmp_path / "report.md").read_text()
    assert report.count("| yes |") + report.count("| no |") == len(findings)
