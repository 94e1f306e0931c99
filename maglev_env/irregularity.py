"""Seeded vertical guideway irregularity r(x): named PSD classes, sampling, and a table for the kernel.

Sign convention (docs/model.md §1): r(x) is the vertical position of the rail (stator) surface under the
magnet, POSITIVE DOWNWARD like the beam deflection u and the vehicle coordinates y1, y2. A rail surface
that lies lower by r narrows the gap of the hanging (EMS) magnet by r:

    h = h0 + y1 - u(vt, t) - r(vt),     dh/dt = y1' - (du/dt along the path) - v dr/dx.

The irregularity enters only the gap (the coil equation and the sensors), not the beam load.

The profile is the sum of
* a stationary Gaussian random part with the one-sided PSD S(Omega) in m^2/(rad/m) (Omega = 2 pi /
  wavelength, rad/m) over the band [2 pi / max_wavelength_m, 2 pi / min_wavelength_m], drawn by the
  spectral representation (Shinozuka & Deodatis 1991, Appl. Mech. Rev. 44(4):191-204): harmonics on the
  uniform grid Omega_k = k dOmega with random phases and amplitudes a_k = sqrt(2 S_k dOmega), where
  S_k dOmega is the EXACT integral of S over the k-th bin (intersected with the band), so that the
  ensemble variance equals the integral of S over the band to round-off even where S is steep. The sum is
  evaluated by one inverse real FFT (with its exact derivative by a second one) on a grid of step
  ``grid_step_m``; the FFT period is at least twice the requested length, so the profile does not repeat
  within an episode;
* an optional deterministic span-periodic part (girder camber and creep), phase-locked to the supports:
  r_p(x) = - sum_j a_j (1 - cos(2 pi j x / L)) / 2 (zero over every support; for a_j > 0 the rail is
  higher at mid-span by a_1: an upward creep camber).

The spectra available in ``configs/irregularity.yaml`` are RAILWAY spectra (German high-speed low/high
disturbance, FRA class 6), labelled as such; no maglev-measured spectrum with published coefficients was
available (see the YAML header for the sources and the RMS of each class).

Reset-time cost: the bin amplitudes are cached per (params, FFT size); a 2 x 35 m profile at the default
2.5 cm step (an 8192-point FFT pair) costs about 0.1 ms (``python -m maglev_env.irregularity``).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .params import CONFIG_DIR, ParameterError, _load_yaml, _set, check_range

FAMILIES = ("none", "german", "fra")
FRA_K = 0.25  # the FRA spectra's constant k (Garg & Dukkipati 1984)
MAX_PERIODIC_TERMS = 8
DEFAULT_POINTS_PER_MIN_WAVELENGTH = 20  # linear interpolation error of the shortest component <= 1.3 %


@dataclass(frozen=True)
class IrregularityParams:
    """A guideway irregularity class (SI units; docs/model.md §1).

    ``family``: "none" (smooth guideway, the paper's), "german" (S = A Wc^2 / ((W^2 + Wr^2)(W^2 + Wc^2)),
    German high-speed railway spectra) or "fra" (S = k A Wc^2 / (W^2 (W^2 + Wc^2)), k = 0.25, FRA railway
    track classes). ``amplitude_m2_rad_per_m`` is A, ``cutoff_rad_per_m`` Wc, ``corner_rad_per_m`` Wr
    (german only). The random part is band-limited to wavelengths [min_wavelength_m, max_wavelength_m].
    ``n_harmonics``: the least number of harmonics inside the band (the FFT is enlarged to reach it).
    ``grid_step_m``: the table step (default min_wavelength_m / 20; at most min_wavelength_m / 4).
    ``periodic_amplitudes_m``: camber a_j of the span-periodic part at wavelengths L / j, j = 1, 2, ...,
    with L = ``periodic_span_m``.
    """

    name: str = "custom"
    family: str = "german"
    amplitude_m2_rad_per_m: float = 4.032e-7
    cutoff_rad_per_m: float = 0.8246
    corner_rad_per_m: float = 0.0206
    min_wavelength_m: float = 0.5
    max_wavelength_m: float = 100.0
    n_harmonics: int = 256
    grid_step_m: float | None = None
    periodic_span_m: float = 35.0
    periodic_amplitudes_m: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a string, got {self.name!r}")
        if self.family not in FAMILIES:
            raise ParameterError(f"family must be one of {list(FAMILIES)}, got {self.family!r}")
        _set(self, "amplitude_m2_rad_per_m",
             check_range("amplitude_m2_rad_per_m", self.amplitude_m2_rad_per_m, 0.0, low_open=False))
        _set(self, "cutoff_rad_per_m", check_range("cutoff_rad_per_m", self.cutoff_rad_per_m, 0.0))
        _set(self, "corner_rad_per_m", check_range("corner_rad_per_m", self.corner_rad_per_m, 0.0))
        if self.family == "german" and math.isclose(self.corner_rad_per_m, self.cutoff_rad_per_m):
            raise ParameterError("corner_rad_per_m must differ from cutoff_rad_per_m for the german family, "
                                 f"got both {self.cutoff_rad_per_m!r}")
        _set(self, "min_wavelength_m", check_range("min_wavelength_m", self.min_wavelength_m, 0.0, 1e4))
        _set(self, "max_wavelength_m", check_range("max_wavelength_m", self.max_wavelength_m, 0.0, 1e5))
        if self.max_wavelength_m <= self.min_wavelength_m:
            raise ParameterError(f"max_wavelength_m must exceed min_wavelength_m ({self.min_wavelength_m:g} m), "
                                 f"got {self.max_wavelength_m!r}")
        _set(self, "n_harmonics", check_range("n_harmonics", self.n_harmonics, 0.0, 1_000_000, integer=True))
        if self.grid_step_m is None:
            _set(self, "grid_step_m", self.min_wavelength_m / DEFAULT_POINTS_PER_MIN_WAVELENGTH)
        else:
            _set(self, "grid_step_m", check_range("grid_step_m", self.grid_step_m, 0.0, self.min_wavelength_m / 4.0))
        _set(self, "periodic_span_m", check_range("periodic_span_m", self.periodic_span_m, 0.0))
        amps = self.periodic_amplitudes_m
        if isinstance(amps, (int, float)):
            amps = (amps,)
        try:
            amps = tuple(amps)
        except TypeError:
            raise ParameterError(f"periodic_amplitudes_m must be a sequence of numbers (m), got {amps!r}") from None
        if len(amps) > MAX_PERIODIC_TERMS:
            raise ParameterError(f"periodic_amplitudes_m must have at most {MAX_PERIODIC_TERMS} terms, got {len(amps)}")
        _set(self, "periodic_amplitudes_m",
             tuple(check_range(f"periodic_amplitudes_m[{j}]", a, -0.1, 0.1) for j, a in enumerate(amps)))

    @property
    def is_smooth(self) -> bool:
        """True when the profile is exactly zero everywhere (the paper's smooth guideway)."""
        random_off = self.family == "none" or self.amplitude_m2_rad_per_m == 0.0
        return random_off and not any(self.periodic_amplitudes_m)

    @property
    def band_rad_per_m(self) -> tuple[float, float]:
        """(Omega_min, Omega_max) = (2 pi / max_wavelength_m, 2 pi / min_wavelength_m) in rad/m."""
        return 2.0 * math.pi / self.max_wavelength_m, 2.0 * math.pi / self.min_wavelength_m


def _as_omega(omega_rad_per_m) -> np.ndarray:
    omega = np.asarray(omega_rad_per_m, dtype=np.float64)
    if not np.all(np.isfinite(omega)) or np.any(omega < 0.0):
        raise ValueError("omega_rad_per_m must be finite and >= 0 (a one-sided PSD), got values outside that")
    return omega


def psd(omega_rad_per_m, params: IrregularityParams, band_limited: bool = True) -> np.ndarray:
    """One-sided PSD S(Omega) of the random part, m^2/(rad/m), at spatial frequencies Omega (rad/m).

    With ``band_limited`` (default) S is zero outside the class's wavelength band: the PSD of the profile
    that ``sample_profile`` draws. Variance = integral of S over Omega from 0 to infinity.
    """
    if not isinstance(params, IrregularityParams):
        raise TypeError(f"params must be IrregularityParams, got {type(params).__name__}")
    omega = _as_omega(omega_rad_per_m)
    a, wc = params.amplitude_m2_rad_per_m, params.cutoff_rad_per_m
    w2 = omega * omega
    with np.errstate(divide="ignore"):
        if params.family == "german":
            s = a * wc ** 2 / ((w2 + params.corner_rad_per_m ** 2) * (w2 + wc ** 2))
        elif params.family == "fra":
            s = FRA_K * a * wc ** 2 / (w2 * (w2 + wc ** 2))
        else:
            s = np.zeros_like(omega)
    if band_limited:
        lo, hi = params.band_rad_per_m
        s = np.where((omega >= lo) & (omega <= hi), s, 0.0)
    return s


def _cumulative_psd(omega: np.ndarray, params: IrregularityParams) -> np.ndarray:
    """An antiderivative of the (unlimited) S at omega > 0, closed form (partial fractions)."""
    a, wc = params.amplitude_m2_rad_per_m, params.cutoff_rad_per_m
    if params.family == "german":
        wr = params.corner_rad_per_m
        return a * wc ** 2 / (wc ** 2 - wr ** 2) * (np.arctan(omega / wr) / wr - np.arctan(omega / wc) / wc)
    if params.family == "fra":
        return FRA_K * a * (-1.0 / omega - np.arctan(omega / wc) / wc)
    return np.zeros_like(omega)


def band_variance_m2(params: IrregularityParams) -> float:
    """Variance of the random part (m^2): the integral of S over the band, in closed form."""
    lo, hi = params.band_rad_per_m
    f = _cumulative_psd(np.array([lo, hi]), params)
    return float(f[1] - f[0])


def periodic_profile(params: IrregularityParams, x_m) -> tuple[np.ndarray, np.ndarray]:
    """The span-periodic part r_p(x) = -sum_j a_j (1 - cos(2 pi j x / L)) / 2 and its slope, at x (m)."""
    x = np.asarray(x_m, dtype=np.float64)
    r = np.zeros_like(x)
    drdx = np.zeros_like(x)
    for j, a in enumerate(params.periodic_amplitudes_m, start=1):
        k = 2.0 * math.pi * j / params.periodic_span_m
        r -= 0.5 * a * (1.0 - np.cos(k * x))
        drdx -= 0.5 * a * k * np.sin(k * x)
    return r, drdx


def _fft_size(params: IrregularityParams, n_points: int) -> int:
    """Power of two M with period M dx >= 2 x the table, >= 2 max wavelengths, and >= n_harmonics in band."""
    dx = params.grid_step_m
    lo, hi = params.band_rad_per_m
    need = max(2 * n_points, 2.0 * params.max_wavelength_m / dx,
               params.n_harmonics * 2.0 * math.pi / ((hi - lo) * dx), 16)
    return 1 << int(math.ceil(math.log2(need)))


@lru_cache(maxsize=64)
def _bin_amplitudes(params: IrregularityParams, fft_size: int) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(a_k, Omega_k) for the active bins k0..k1-1 of an FFT of size fft_size: a_k = sqrt(2 int_bin S)."""
    d_omega = 2.0 * math.pi / (fft_size * params.grid_step_m)
    lo, hi = params.band_rad_per_m
    k0 = max(1, int(math.floor(lo / d_omega + 0.5)))
    k1 = min(fft_size // 2, int(math.floor(hi / d_omega + 0.5)) + 1)
    k = np.arange(k0, k1)
    edges = np.clip(np.concatenate([k - 0.5, [k1 - 0.5]]) * d_omega, lo, hi)
    power = np.diff(_cumulative_psd(edges, params))  # exact integral of S over each bin within the band
    amp = np.sqrt(2.0 * np.maximum(power, 0.0))
    amp.setflags(write=False)
    omega = k * d_omega
    omega.setflags(write=False)
    return amp, omega, k0, k1


@dataclass(frozen=True)
class IrregularityProfile:
    """A sampled profile on a uniform grid: x_i = x0_m + i dx_m, r_m[i] (m, positive down), drdx[i] (m/m).

    This is the table the kernel interpolates linearly at x = vt (``table()`` gives x0, dx, r, drdx).
    """

    x0_m: float
    dx_m: float
    r_m: np.ndarray
    drdx: np.ndarray
    params: IrregularityParams

    @property
    def positions_m(self) -> np.ndarray:
        return self.x0_m + self.dx_m * np.arange(self.r_m.size)

    @property
    def length_m(self) -> float:
        return self.dx_m * (self.r_m.size - 1)

    def table(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        return self.x0_m, self.dx_m, self.r_m, self.drdx

    def at(self, x_m) -> tuple[np.ndarray, np.ndarray]:
        """(r, dr/dx) at positions x (m) by linear interpolation on the grid (held constant past the ends)."""
        return interpolate(self.x0_m, self.dx_m, self.r_m, self.drdx, x_m)


def step_profile(height_m: float, x_step_m: float = 5.0, ramp_m: float = 0.05, length_m: float = 80.0,
                 dx_m: float = 0.01) -> IrregularityProfile:
    """A deterministic rail step (the ``irregularity`` argument of the env): the rail rises by ``height_m`` (m; r
    is positive downward, so the gap shrinks) over a linear ramp of ``ramp_m`` starting at ``x_step_m``, on a
    table of ``length_m`` at spacing ``dx_m``. For disturbance-rejection and saturation tests, not a spectrum."""
    x = np.arange(0.0, length_m + dx_m, dx_m)
    s = np.clip((x - x_step_m) / ramp_m, 0.0, 1.0)
    slope = np.where((x > x_step_m) & (x < x_step_m + ramp_m), -height_m / ramp_m, 0.0)
    return IrregularityProfile(0.0, dx_m, -height_m * s, slope, IrregularityParams(name="step", family="none"))


def interpolate(x0_m: float, dx_m: float, r_m: np.ndarray, drdx: np.ndarray, x_m):
    """Linear interpolation of the table at x (the reference for the kernel's compiled version)."""
    u = (np.asarray(x_m, dtype=np.float64) - x0_m) / dx_m
    n = r_m.size
    i = np.clip(np.floor(u).astype(np.int64), 0, n - 2)
    w = np.clip(u - i, 0.0, 1.0)
    return r_m[i] * (1.0 - w) + r_m[i + 1] * w, drdx[i] * (1.0 - w) + drdx[i + 1] * w


def _rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be a numpy Generator or an int seed, got {type(rng).__name__}")


def sample_profile(params: IrregularityParams, length_m: float, rng) -> IrregularityProfile:
    """One seeded profile r(x), dr/dx on [0, length_m] (the table reaches at least length_m + dx).

    Same params and same generator state give the same profile; the generator is advanced by exactly the
    number of active harmonics (independent of length_m's digits beyond what sets the FFT size).
    The "none" class (or a zero class) gives exact zeros and draws nothing.
    """
    dx, n_points = _grid(params, length_m)
    gen = _rng(rng)

    def random_part() -> tuple[np.ndarray, np.ndarray]:
        fft_size = _fft_size(params, n_points)
        amp, omega, k0, k1 = _bin_amplitudes(params, fft_size)
        phase = gen.uniform(0.0, 2.0 * math.pi, size=amp.size)
        spec = np.zeros((2, fft_size // 2 + 1), dtype=np.complex128)
        # irfft(X)_j = (2/M) sum_k Re(X_k e^{i 2 pi k j / M}) for 0 < k < M/2: X_k = (M/2) a_k e^{i phi_k}
        coef = (0.5 * fft_size) * amp * np.exp(1j * phase)
        spec[0, k0:k1] = coef
        spec[1, k0:k1] = 1j * omega * coef  # d/dx of a_k cos(W x + phi) is Re(i W a_k e^{i(W x + phi)})
        both = np.fft.irfft(spec, n=fft_size, axis=1)[:, :n_points]
        return both[0].copy(), both[1].copy()

    return _assemble(params, dx, n_points, random_part)


def _grid(params: IrregularityParams, length_m: float) -> tuple[float, int]:
    """(table step dx in m, points) of a profile on [0, length_m]: the table reaches at least length_m + dx."""
    if not isinstance(params, IrregularityParams):
        raise TypeError(f"params must be IrregularityParams, got {type(params).__name__}")
    length_m = check_range("length_m", length_m, 0.0, 1e6)
    dx = params.grid_step_m
    return dx, int(math.floor(length_m / dx)) + 2


def _assemble(params: IrregularityParams, dx: float, n_points: int, random_part) -> IrregularityProfile:
    """The profile of ``params`` on the grid: exact zeros for a smooth class; else ``random_part()`` (r, dr/dx)
    where the class has a random part, plus the span-periodic part phase-locked to the supports."""
    if params.is_smooth:
        zeros = np.zeros(n_points)
        return IrregularityProfile(0.0, dx, zeros, zeros.copy(), params)
    if params.family != "none" and params.amplitude_m2_rad_per_m > 0.0:
        r, drdx = random_part()
    else:
        r, drdx = np.zeros(n_points), np.zeros(n_points)
    if any(params.periodic_amplitudes_m):
        rp, dp = _periodic_table(params, n_points)
        r += rp
        drdx += dp
    return IrregularityProfile(0.0, dx, r, drdx, params)


BANK_SEED = 20261214  # the bank's fixed seed: the bank is part of the task's definition, like its PSD
#: the rail banks (the env's ``rail_bank``): "test", the realization every evaluation and the benchmark use (today's
#: rails, unchanged), and "train", another realization of the same class that only training draws from, so that no
#: evaluation rail is ever trained on (train and test levels kept apart, as benchmarks of generalisation do)
RAIL_BANKS = ("test", "train")
#: the training bank's generator: a child of the bank's seed (spawn key), a stream that no integer seed gives
TRAIN_SPAWN_KEY = (1,)


def check_rail_bank(value) -> str:
    """``value`` if it names a rail bank (``RAIL_BANKS``), else ParameterError naming rail_bank and the banks."""
    if not isinstance(value, str) or value not in RAIL_BANKS:
        raise ParameterError(f"rail_bank must be one of {', '.join(repr(b) for b in RAIL_BANKS)}, got {value!r:.60}")
    return value


def episode_generator(seed: int, rail_bank: str = "test") -> np.random.Generator:
    """The generator of an independent profile (``irregularity_bank_m=0``) of reset seed ``seed``: the test bank's
    is ``default_rng(seed)`` (today's); the training bank's a child of it (``SeedSequence(seed, spawn_key)``), whose
    stream differs from that of every integer seed."""
    if check_rail_bank(rail_bank) == "test":
        return np.random.default_rng(seed)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=TRAIN_SPAWN_KEY)))


@lru_cache(maxsize=8)
def _bank(params: IrregularityParams, bank_length_m: float, rail_bank: str = "test") -> IrregularityProfile:
    """The random part of ``params`` sampled once over ``bank_length_m`` (read-only; periodic part excluded), from
    the realization of ``rail_bank`` ("test": today's; "train": an independent one, ``episode_generator``)."""
    random_only = replace(params, periodic_amplitudes_m=())
    bank = sample_profile(random_only, bank_length_m, episode_generator(BANK_SEED, rail_bank))
    bank.r_m.setflags(write=False)
    bank.drdx.setflags(write=False)
    return bank


def bank_start(seed: int, n_bank: int, n_points: int) -> int:
    """The grid index where the window of reset seed ``seed`` starts in a bank of ``n_bank`` points."""
    # the start from the seed through a multiplicative (Fibonacci) hash: consecutive seeds land far apart
    return ((int(seed) * 0x9E3779B97F4A7C15) % (1 << 64)) % (n_bank - n_points)


def bank_window(params: IrregularityParams, length_m: float, seed: int,
                bank_length_m: float = 20_000.0, rail_bank: str = "test") -> IrregularityProfile:
    """A profile on [0, length_m]: the window of a long realization of the random part (``bank_length_m`` of track,
    sampled once per process by ``sample_profile``) that starts at a grid point hashed from ``seed``, plus the
    span-periodic part, phase-locked to the supports as in ``sample_profile``. ``rail_bank``: which realization
    ("test": every evaluation's; "train": training's own, ``RAIL_BANKS``).

    Why: an episode reset then costs a slice instead of an FFT of twice the guideway (about 0.18 ms, which made
    reset-heavy training on the rough task twice as slow as on the smooth one). A window of a stationary
    realization has the same spectrum; windows whose starts are more than a few maximum wavelengths apart are
    practically independent, so 20 km of track hold ~200 independent guideways, at any of 800,000 offsets. Same
    seed, same profile.
    """
    dx, n_points = _grid(params, length_m)
    check_rail_bank(rail_bank)

    def random_part() -> tuple[np.ndarray, np.ndarray]:
        bank = _bank(params, float(max(bank_length_m, 4.0 * length_m)), rail_bank)
        start = bank_start(seed, bank.r_m.size, n_points)
        return bank.r_m[start:start + n_points].copy(), bank.drdx[start:start + n_points].copy()

    return _assemble(params, dx, n_points, random_part)


@lru_cache(maxsize=64)
def _periodic_table(params: IrregularityParams, n_points: int) -> tuple[np.ndarray, np.ndarray]:
    """The deterministic periodic part on the grid, computed once per (params, length): resets stay cheap."""
    rp, dp = periodic_profile(params, params.grid_step_m * np.arange(n_points))
    rp.setflags(write=False)
    dp.setflags(write=False)
    return rp, dp


def irregularity_names(path: str | Path | None = None) -> list[str]:
    path = Path(path) if path else CONFIG_DIR / "irregularity.yaml"
    return list(_load_yaml(path))


def load_irregularity(name_or_params: Any = None, path: str | Path | None = None) -> IrregularityParams:
    """Resolve None (-> "none"), a class name from ``configs/irregularity.yaml``, a mapping of fields, or
    IrregularityParams (returned as is)."""
    if isinstance(name_or_params, IrregularityParams):
        return name_or_params
    if name_or_params is None:
        name_or_params = "none"
    if isinstance(name_or_params, Mapping):
        return _from_fields(dict(name_or_params), "irregularity mapping")
    if not isinstance(name_or_params, str):
        raise TypeError("irregularity must be None, a class name, a mapping or IrregularityParams, "
                        f"got {type(name_or_params).__name__}")
    path = Path(path) if path else CONFIG_DIR / "irregularity.yaml"
    table = _load_yaml(path)
    if name_or_params not in table:
        raise ParameterError(f"irregularity must be one of {sorted(table)}, got {name_or_params!r}")
    return _from_fields({"name": name_or_params, **(table[name_or_params] or {})}, f"{path}[{name_or_params}]")


def _from_fields(data: dict, source: str) -> IrregularityParams:
    allowed = set(IrregularityParams.__dataclass_fields__)
    unknown = set(data) - allowed
    if unknown:
        raise ParameterError(f"{source}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    return IrregularityParams(**data)


def _main() -> None:  # pragma: no cover - a measurement printout
    import time

    print(f"{'class':8s} {'random rms (mm)':>16s} {'periodic rms about mean (mm)':>30s}")
    for name in irregularity_names():
        p = load_irregularity(name)
        rms = math.sqrt(band_variance_m2(p)) * 1e3 if p.family != "none" else 0.0
        per = math.sqrt(sum(a * a for a in p.periodic_amplitudes_m) / 8.0) * 1e3
        print(f"{name:8s} {rms:16.3f} {per:30.3f}")
    p = load_irregularity("medium")
    rng = np.random.default_rng(0)
    sample_profile(p, 70.0, rng)
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        sample_profile(p, 70.0, rng)
    print(f"sample_profile(medium, 70 m): {(time.perf_counter() - t0) / n * 1e3:.3f} ms per profile "
          f"({int(70.0 / p.grid_step_m) + 2} points, dx = {p.grid_step_m} m)")


if __name__ == "__main__":
    _main()
