"""Guideway irregularity (maglev_env.irregularity) against independent references.

* the ensemble PSD of sampled profiles (scipy.signal.welch, averaged over seeds) against psd();
* the ensemble mean square against the integral of psd() (scipy.integrate.quad);
* dr/dx against a finite difference of r; the periodic part against its closed form at known points;
* the linear gap response of the gap-pid loop (tests/reference/irregularity_response.py) against
  scipy.signal (freqresp and a time-domain lsim steady state), and its physical limits.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import integrate, signal

from maglev_env.irregularity import (
    IrregularityParams,
    band_variance_m2,
    bank_window,
    irregularity_names,
    load_irregularity,
    periodic_profile,
    psd,
    sample_profile,
)
from maglev_env.params import load_vehicle
from tests.reference import irregularity_response as ref
from tests.reference.linear_pid import Magnet

WELCH_SEEDS = 96
WELCH_LENGTH_M = 4000.0
WELCH_STEP_M = 0.1  # lambda_min / 5: Nyquist 31 rad/m, above the band's 12.6 rad/m
WELCH_NPERSEG = 8192  # 819 m segments: resolution 2 pi / 819 = 0.0077 rad/m


def _quad_variance(params):
    lo, hi = params.band_rad_per_m
    # split at the spectrum's corners, where S bends: quad then converges to round-off
    points = [p for p in (params.corner_rad_per_m, params.cutoff_rad_per_m) if lo < p < hi]
    value, _ = integrate.quad(lambda w: float(psd(w, params)), lo, hi, points=points or None, limit=400,
                              epsabs=0.0, epsrel=1e-10)
    return value


@pytest.fixture(scope="module", params=["low", "fra6"])
def welch_ensemble(request):
    params = dataclasses.replace(load_irregularity(request.param), grid_step_m=WELCH_STEP_M)
    rng = np.random.default_rng(2024)
    spectra, mean_squares = [], []
    for _ in range(WELCH_SEEDS):
        prof = sample_profile(params, WELCH_LENGTH_M, rng)
        f, p = signal.welch(prof.r_m, fs=1.0 / WELCH_STEP_M, window="hann", nperseg=WELCH_NPERSEG,
                            detrend=False, scaling="density")
        spectra.append(p)
        mean_squares.append(np.mean(prof.r_m ** 2))
    # Welch gives m^2 per (cycle/m) at f = Omega / (2 pi): S(Omega) = P(f) / (2 pi)
    return params, 2.0 * np.pi * f, np.mean(spectra, axis=0) / (2.0 * np.pi), np.array(mean_squares)


def test_welch_psd_of_sampled_profiles_matches_psd(welch_ensemble):
    """Seed-averaged Welch PSD within 15 % of psd() over the band, in 24 log-spaced bands.

    Excluded: 4 Welch resolutions (0.031 rad/m) next to each band edge, where the Hann window smears the
    band-limit step of the sampled process over its main lobe (+-2 bins) and the estimate is ~half S.
    """
    params, omega, welch, _ = welch_ensemble
    lo, hi = params.band_rad_per_m
    res = 2.0 * np.pi / (WELCH_NPERSEG * WELCH_STEP_M)
    edges = np.geomspace(lo + 4 * res, hi - 4 * res, 25)
    truth = psd(omega, params)
    worst = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (omega >= a) & (omega < b)
        assert sel.sum() >= 1
        ratio = welch[sel].mean() / truth[sel].mean()
        worst = max(worst, abs(ratio - 1.0))
        assert ratio == pytest.approx(1.0, abs=0.15), (a, b, ratio)
    assert worst < 0.06  # measured 2.7 % (low and fra6, 96 seeds): the 15 % is the acceptance bound
    # outside the band (beyond the window's leakage) the profile has no power at all
    out = (omega > hi + 10 * res) | (omega < lo - 10 * res) & (omega > 0)
    assert welch[out].max() < 1e-6 * truth.max()


def test_sampled_mean_square_matches_quad_integral_of_psd(welch_ensemble):
    """Ensemble mean square (96 profiles of 4 km) within 4 % of the quad integral of psd() over the band
    (the spread of one profile's mean square is ~10 %, so 96 give ~1 %)."""
    params, _, _, mean_squares = welch_ensemble
    variance = _quad_variance(params)
    assert mean_squares.mean() == pytest.approx(variance, rel=0.04)


@pytest.mark.parametrize("name", ["low", "high", "fra6"])
def test_closed_form_band_variance_equals_quad(name):
    params = load_irregularity(name)
    assert band_variance_m2(params) == pytest.approx(_quad_variance(params), rel=1e-8)


def test_class_rms_are_the_documented_ones():
    """The RMS written in configs/irregularity.yaml (mm over 0.5-100 m), from quad."""
    documented = {"low": 2.34, "medium": 2.34, "high": 3.83, "fra6": 3.46}
    for name, rms_mm in documented.items():
        assert math.sqrt(_quad_variance(load_irregularity(name))) * 1e3 == pytest.approx(rms_mm, abs=0.006)


def test_default_table_step_and_slope():
    """The kernel table: 2 x 35 m at the default step (lambda_min / 20) reaches past 70 m, and dr/dx agrees
    with a central difference of r (error (W dx)^2 / 6 <= 1.6 % at the shortest wavelength)."""
    params = load_irregularity("high")
    prof = sample_profile(params, 70.0, np.random.default_rng(7))
    x0, dx, r, drdx = prof.table()
    assert x0 == 0.0 and dx == pytest.approx(0.025)
    assert prof.positions_m[-1] >= 70.0 + dx - 1e-12
    fd = (r[2:] - r[:-2]) / (2 * dx)
    err = np.sqrt(np.mean((fd - drdx[1:-1]) ** 2)) / np.sqrt(np.mean(drdx ** 2))
    assert err < 0.01
    # linear interpolation: exact at nodes, the chord at midpoints
    ri, di = prof.at(prof.positions_m[10:13])
    np.testing.assert_array_equal(ri, r[10:13])
    rm, _ = prof.at(prof.positions_m[10] + 0.5 * dx)
    assert rm == pytest.approx(0.5 * (r[10] + r[11]), rel=1e-12)


def test_periodic_part_closed_form():
    """r_p = -sum a_j (1 - cos(2 pi j x / L))/2: zero over the supports, -a1 at mid-span, -a1/2 - a2 at L/4;
    and "medium" is exactly "low" plus the periodic part for the same seed (same random harmonics)."""
    med = load_irregularity("medium")
    a1, a2 = med.periodic_amplitudes_m
    L = med.periodic_span_m
    r, _ = periodic_profile(med, [0.0, L / 4, L / 2, L, 2 * L])
    np.testing.assert_allclose(r, [0.0, -a1 / 2 - a2, -a1, 0.0, 0.0], atol=1e-15)
    low = load_irregularity("low")
    pm = sample_profile(med, 70.0, 5)
    pl = sample_profile(low, 70.0, 5)
    rp, dp = periodic_profile(med, pm.positions_m)
    np.testing.assert_allclose(pm.r_m - pl.r_m, rp, atol=1e-15)
    np.testing.assert_allclose(pm.drdx - pl.drdx, dp, atol=1e-15)


def test_same_seed_same_profile_different_seeds_differ():
    params = load_irregularity("medium")
    a = sample_profile(params, 70.0, np.random.default_rng(3))
    b = sample_profile(params, 70.0, np.random.default_rng(3))
    c = sample_profile(params, 70.0, np.random.default_rng(4))
    np.testing.assert_array_equal(a.r_m, b.r_m)
    np.testing.assert_array_equal(a.drdx, b.drdx)
    assert np.sqrt(np.mean((a.r_m - c.r_m) ** 2)) > 1e-4
    np.testing.assert_array_equal(sample_profile(params, 70.0, 3).r_m, a.r_m)  # an int seed is the same


def test_none_is_exactly_zero_and_draws_nothing():
    params = load_irregularity(None)
    assert params.family == "none" and params.is_smooth
    assert load_irregularity("none") == params
    rng = np.random.default_rng(11)
    state = rng.bit_generator.state
    prof = sample_profile(params, 70.0, rng)
    assert not prof.r_m.any() and not prof.drdx.any()
    assert rng.bit_generator.state == state
    assert not psd(np.linspace(0.1, 10.0, 7), params).any()


def test_every_yaml_class_loads():
    names = irregularity_names()
    assert {"none", "low", "medium", "high"} <= set(names)
    for name in names:
        p = load_irregularity(name)
        assert p.name == name
        assert p.is_smooth == (name == "none")


@pytest.mark.parametrize("field, value", [
    ("family", "iso8608"),
    ("amplitude_m2_rad_per_m", -1e-7),
    ("cutoff_rad_per_m", 0.0),
    ("corner_rad_per_m", float("nan")),
    ("min_wavelength_m", 0.0),
    ("max_wavelength_m", 0.4),
    ("n_harmonics", 2.5),
    ("grid_step_m", 0.2),
    ("periodic_span_m", -35.0),
    ("periodic_amplitudes_m", ("1 mm",)),
    ("periodic_amplitudes_m", (1e-3,) * 9),
])
def test_bad_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        IrregularityParams(**{field: value})


def test_bad_calls():
    with pytest.raises(ValueError, match="irregularity must be one of"):
        load_irregularity("bumpy")
    with pytest.raises(ValueError, match="unknown key"):
        load_irregularity({"family": "german", "amplitude": 1e-7})
    with pytest.raises(TypeError, match="irregularity"):
        load_irregularity(3.0)
    with pytest.raises(ValueError, match="omega_rad_per_m"):
        psd([-1.0], load_irregularity("low"))
    with pytest.raises(ValueError, match="length_m"):
        sample_profile(load_irregularity("low"), -1.0, 0)
    with pytest.raises(TypeError, match="rng"):
        sample_profile(load_irregularity("low"), 70.0, "seed")
    with pytest.raises(TypeError, match="params"):
        psd([1.0], "low")


# ---- the linear gap response reference (used by phase 2's closed-loop check) ----

def _loop(name):
    from agents.controllers import gap_pid_gains

    vehicle = load_vehicle(name)
    gains = gap_pid_gains(vehicle, 1e-3)
    return Magnet.from_vehicle(vehicle), gains, ref.gap_pid_loop_from_gains(Magnet.from_vehicle(vehicle), gains)


@pytest.mark.parametrize("name", ["MG-1", "MG-2"])
def test_reference_loop_is_the_controllers_linearisation(name):
    """Rebuilt here from the vehicle equations; with r = 0 it equals agents.controllers' matrix."""
    from agents.controllers import linearized_gap_pid_matrix

    _, gains, loop = _loop(name)
    np.testing.assert_allclose(loop.A, linearized_gap_pid_matrix(load_vehicle(name), gains), rtol=1e-13, atol=0)
    assert np.linalg.eigvals(loop.A).real.max() < 0


CASES = [(150.0, 35.0), (300.0, 10.0), (450.0, 100.0), (100.0, 2.0), (315.0, 17.5)]


@pytest.mark.parametrize("name", ["MG-1", "MG-2"])
@pytest.mark.parametrize("speed_kmh, wavelength_m", CASES)
def test_gap_response_matches_freqresp_and_lsim(name, speed_kmh, wavelength_m):
    """|H(jw)| against scipy.signal.freqresp of the single-input realisation (1e-9) and against the steady
    amplitude of a time-domain lsim of the TWO-input system (r and r' fed separately) to 0.2 %."""
    mg, gains, loop = _loop(name)
    v = speed_kmh / 3.6
    w = 2 * np.pi * v / wavelength_m
    amp = 1e-3
    expected = ref.gap_response_amplitude_m(mg, gains, v, wavelength_m, amp)
    _, h = signal.freqresp(signal.StateSpace(*loop.single_input_state_space()), w=[w])
    assert abs(h[0]) * amp == pytest.approx(expected, rel=1e-9)
    # time domain: start at rest, wait out the slowest pole (12 time constants), fit the last 5 periods;
    slowest = -np.linalg.eigvals(loop.A).real.max()
    period = 2 * np.pi / w
    t_end = 12.0 / slowest + 10 * period
    dt = min(period / 256, 1e-3)  # lsim's first-order hold of the input: error ~ (w dt)^2, and the fast pole
    t = np.arange(0.0, t_end, dt)
    u = np.column_stack([amp * np.sin(w * t), amp * w * np.cos(w * t)])  # r(t) and r'(t) = v dr/dx
    sys2 = signal.StateSpace(loop.A, np.column_stack([loop.b_r, loop.b_rd]), loop.c[None, :],
                             np.array([[loop.d, 0.0]]))
    _, e, _ = signal.lsim(sys2, u, t)
    tail = t >= t_end - 5 * period
    basis = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    coef, *_ = np.linalg.lstsq(basis, e[tail], rcond=None)
    assert math.hypot(*coef) == pytest.approx(expected, rel=2e-3)


def test_gap_response_physical_limits():
    """Long wavelengths: the magnet follows the rail (integral action, |H| -> 0 like w);
    short wavelengths: it cannot, the gap sees the whole irregularity (|H| -> 1)."""
    mg, gains, loop = _loop("MG-1")
    assert abs(loop.transfer(1j * 1e-3)) < 1e-3
    assert abs(loop.transfer(1j * 1e4)) == pytest.approx(1.0, abs=0.01)


def test_bank_windows_have_the_psd_and_are_practically_independent():
    """The env's default profiles are 70 m windows of one 20 km realization (``bank_window``): the Welch PSD of
    200 windows at seed-drawn starts is within 15 % of psd() over the wavelengths a 70 m window resolves (its
    segments are 35 m; 0.5-10 m here), windows whose starts are 1 km apart correlate no more than independent
    realizations, and the same seed gives the same window."""
    params = load_irregularity("low")
    length_m = 70.0
    rng = np.random.default_rng(7)
    seeds = rng.integers(0, 2 ** 62, size=200)
    spectra = []
    for k in seeds:
        prof = bank_window(params, length_m, int(k))
        f, p = signal.welch(prof.r_m, fs=1.0 / params.grid_step_m, window="hann", nperseg=1400, detrend="linear",
                            scaling="density")
        spectra.append(p)
    omega = 2.0 * np.pi * f
    welch = np.mean(spectra, axis=0) / (2.0 * np.pi)
    truth = psd(omega, params)
    edges = np.geomspace(2.0 * np.pi / 10.0, 2.0 * np.pi / 0.55, 9)
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (omega >= a) & (omega < b)
        assert welch[sel].mean() / truth[sel].mean() == pytest.approx(1.0, abs=0.15), (a, b)
    # windows 1 km apart (start k and k + 40,000 grid points of 2.5 cm) correlate as little as two independent
    # realizations do: the same estimator (sample correlation of 70 m windows, dominated by the long waves, hence
    # noisy) over 60 pairs of each; measured mean correlation 0.03 (bank) and 0.07 (independent), |rho| 0.33, 0.36
    def rho(a, b):
        return np.corrcoef(a - a.mean(), b - b.mean())[0, 1]

    from maglev_env.irregularity import _bank

    table = _bank(params, 20_000.0).r_m
    n = bank_window(params, length_m, 0).r_m.size
    starts = [int(k) % (table.size - n - 40_000) for k in seeds[:60]]
    bank = [rho(table[s:s + n], table[s + 40_000:s + 40_000 + n]) for s in starts]
    gen = np.random.default_rng(3)
    independent = [rho(sample_profile(params, length_m, gen).r_m, sample_profile(params, length_m, gen).r_m)
                   for _ in range(60)]
    assert abs(np.mean(bank)) < 0.15
    assert np.mean(np.abs(bank)) < np.mean(np.abs(independent)) + 0.1
    same = bank_window(params, length_m, 123)
    again = bank_window(params, length_m, 123)
    assert same.r_m.tobytes() == again.r_m.tobytes()
    # consecutive seeds give unrelated windows (hashed starts), not the bank shifted by one grid point
    nxt = bank_window(params, length_m, 124)
    assert np.abs(nxt.r_m - same.r_m).max() > 0.5 * np.std(same.r_m)


def test_step_profile_is_the_ramp_it_names():
    from maglev_env.irregularity import interpolate, step_profile

    p = step_profile(2e-3, x_step_m=5.0, ramp_m=0.05, length_m=20.0, dx_m=0.01)
    r, drdx = interpolate(p.x0_m, p.dx_m, p.r_m, p.drdx, np.array([4.0, 5.025, 6.0, 19.0]))
    np.testing.assert_allclose(r, [0.0, -1e-3, -2e-3, -2e-3], atol=1e-12)   # r positive downward: the rail rises
    np.testing.assert_allclose(drdx[[0, 2, 3]], 0.0)
    assert drdx[1] == pytest.approx(-2e-3 / 0.05)
    # the slope table integrates to the height table (trapezoid on the grid)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (p.drdx[1:] + p.drdx[:-1]) * p.dx_m)])
    np.testing.assert_allclose(integral, p.r_m, atol=2e-3 * 0.2)
