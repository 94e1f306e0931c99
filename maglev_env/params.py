"""Validated, frozen parameter sets (SI units) for the guideway, the maglev vehicle and the solver.

Values come from the paper's Tables 1-2 through the YAML files in ``configs/`` (docs/model.md §2), the one
source of every default: a field left None (the dataclass default) takes its value from
``CONFIG_DIR/guideway.yaml``, ``solver.yaml`` or the ``DEFAULT_VEHICLE`` entry of ``vehicles.yaml``, read
when the object is made (point ``CONFIG_DIR`` at another folder to change the defaults). Derived
quantities (p0, K0, Gamma0, gamma0, V0) are properties so they can never disagree with the primary data.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .messages import yaml_problem
from .yaml_safe import safe_load

GRAVITY_M_S2 = 9.8  # paper: p0 = (m1 + m2) g = 8.82e4 N with m1 + m2 = 9e3 kg
CONFIG_DIR = Path(__file__).resolve().parent / "configs"
DEFAULT_VEHICLE = "MG-1"  # the vehicles.yaml entry that fills a VehicleParams' missing fields


class ParameterError(ValueError):
    """A parameter is outside its allowed range; the message names it and the range."""


def check_range(name: str, value: Any, low: float | None = None, high: float | None = None,
                low_open: bool = True, high_open: bool = False, integer: bool = False) -> float:
    """Return ``value`` as float (or int) if it lies in the interval, else raise ParameterError naming it."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":  # True is not the number 1 here
        raise ParameterError(f"{name} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} must be a number, got {short_repr(value)}") from None
    if math.isnan(number) or math.isinf(number):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    if integer and number != int(number):
        raise ParameterError(f"{name} must be an integer, got {value!r}")
    lo_bad = low is not None and (number <= low if low_open else number < low)
    hi_bad = high is not None and (number >= high if high_open else number > high)
    if lo_bad or hi_bad:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = ("(" if low_open else "[") + f"{lo}, {hi}" + (")" if high_open or high is None else "]")
        raise ParameterError(f"{name} must be in {interval}, got {value!r}")
    return int(number) if integer else number


def short_repr(value: Any, limit: int = 80) -> str:
    """repr of a bad value, cut to ``limit`` characters: an error message stays one readable line."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def check_seed(name: str, seed: Any) -> int | None:
    """A reset seed: None or an integer >= 0 (Gymnasium's rule), refused with a message naming ``name``."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"{name} must be None or an integer >= 0, got {short_repr(seed)}")
    if seed < 0:
        raise ParameterError(f"{name} must be None or an integer >= 0, got {seed}")
    return int(seed)


def _set(obj: Any, name: str, value: Any) -> None:
    """Store the validated (coerced) value on a frozen dataclass: YAML may give "1.33e10" as a string."""
    object.__setattr__(obj, name, value)


def _fill_from_yaml(obj: Any, file_name: str, entry: str | None = None) -> None:
    """Set the fields of ``obj`` that are None from ``CONFIG_DIR/file_name`` (its ``entry`` table if given)."""
    missing = [f.name for f in fields(obj) if getattr(obj, f.name) is None]
    if not missing:
        return
    path = CONFIG_DIR / file_name
    data = _load_yaml(path)
    if entry is not None:
        data = data.get(entry) or {}
    for name in missing:
        if name not in data:
            raise ParameterError(f"{name} not given and not in {path}" + (f"[{entry}]" if entry else ""))
        _set(obj, name, data[name])


@dataclass(frozen=True)
class GuidewayParams:
    """Uniform Bernoulli-Euler guideway of ``n_spans`` equal simply supported spans (paper Table 1, Eq. 1);
    fields left None take ``guideway.yaml``'s values.

    ``n_spans = 2`` is the paper's continuous two-span beam; ``n_spans = 1`` (a single simply supported
    span) exists for validation against Fryba's closed-form moving-load solution.
    """

    span_length_m: float | None = None
    flexural_rigidity_Nm2: float | None = None
    mass_per_length_kg_m: float | None = None
    damping_Ns_m2: float | None = None
    n_spans: int | None = None

    def __post_init__(self) -> None:
        _fill_from_yaml(self, "guideway.yaml")
        _set(self, "span_length_m", check_range("span_length_m", self.span_length_m, 0.0))
        _set(self, "flexural_rigidity_Nm2", check_range("flexural_rigidity_Nm2", self.flexural_rigidity_Nm2, 0.0))
        _set(self, "mass_per_length_kg_m", check_range("mass_per_length_kg_m", self.mass_per_length_kg_m, 0.0))
        _set(self, "damping_Ns_m2", check_range("damping_Ns_m2", self.damping_Ns_m2, 0.0, low_open=False))
        if self.n_spans not in (1, 2):
            raise ParameterError(f"n_spans must be 1 or 2, got {self.n_spans!r}")
        _set(self, "n_spans", int(self.n_spans))

    @property
    def length_m(self) -> float:
        """Total guideway length (m): 2L for the paper's guideway."""
        return self.n_spans * self.span_length_m


@dataclass(frozen=True)
class VehicleParams:
    """2-DOF maglev oscillator with an attractive (EMS-type) magnet (paper Table 2, Eqs. 4-8).

    y1 (wheel-set/magnet) and y2 (carriage) are positive downward from static equilibrium. Fields left
    None take the ``DEFAULT_VEHICLE`` entry of ``vehicles.yaml``.
    """

    name: str = DEFAULT_VEHICLE
    wheelset_mass_kg: float | None = None
    carriage_mass_kg: float | None = None
    suspension_damping_Ns_m: float | None = None
    suspension_stiffness_N_m: float | None = None
    nominal_current_A: float | None = None
    coil_resistance_ohm: float | None = None
    nominal_gap_m: float | None = None
    gravity_m_s2: float = GRAVITY_M_S2  # not in the YAML: the paper's g for the weight p0

    def __post_init__(self) -> None:
        _fill_from_yaml(self, "vehicles.yaml", DEFAULT_VEHICLE)
        _set(self, "wheelset_mass_kg", check_range("wheelset_mass_kg", self.wheelset_mass_kg, 0.0))
        _set(self, "carriage_mass_kg", check_range("carriage_mass_kg", self.carriage_mass_kg, 0.0))
        _set(self, "suspension_damping_Ns_m", check_range("suspension_damping_Ns_m", self.suspension_damping_Ns_m, 0.0, low_open=False))
        _set(self, "suspension_stiffness_N_m", check_range("suspension_stiffness_N_m", self.suspension_stiffness_N_m, 0.0))
        _set(self, "nominal_current_A", check_range("nominal_current_A", self.nominal_current_A, 0.0))
        _set(self, "coil_resistance_ohm", check_range("coil_resistance_ohm", self.coil_resistance_ohm, 0.0))
        _set(self, "nominal_gap_m", check_range("nominal_gap_m (h0)", self.nominal_gap_m, 0.0, 1.0))
        _set(self, "gravity_m_s2", check_range("gravity_m_s2", self.gravity_m_s2, 0.0))

    # ---- derived quantities (Eqs. 6-8) ----
    @property
    def weight_N(self) -> float:
        """p0 = (m1 + m2) g (Eq. 4)."""
        return (self.wheelset_mass_kg + self.carriage_mass_kg) * self.gravity_m_s2

    @property
    def coupling_factor(self) -> float:
        """K0 = p0 (h0/i0)^2 in N m^2/A^2 (Eq. 6), derived: Table 2's 0.014/0.056 are rounded."""
        return self.weight_N * (self.nominal_gap_m / self.nominal_current_A) ** 2

    @property
    def inductance_factor(self) -> float:
        """Gamma0 = 2 K0 (Eq. 7), the coil's flux coefficient in H m."""
        return 2.0 * self.coupling_factor

    @property
    def nominal_flux(self) -> float:
        """gamma0 = i0/h0 in A/m (Eq. 8's variable gamma = i/h at equilibrium)."""
        return self.nominal_current_A / self.nominal_gap_m

    @property
    def nominal_voltage_V(self) -> float:
        """V0 = R0 i0: the voltage that holds the static equilibrium."""
        return self.coil_resistance_ohm * self.nominal_current_A

    def with_payload(self, carriage_mass_factor: float) -> VehicleParams:
        """The same vehicle with the carriage mass scaled (the magnet's nominal point is kept)."""
        check_range("carriage_mass_factor", carriage_mass_factor, 0.0)
        return replace(self, carriage_mass_kg=self.carriage_mass_kg * carriage_mass_factor)


@dataclass(frozen=True)
class SolverParams:
    """Newmark average-acceleration incremental-iterative solver settings (paper Section 5, docs/model.md §4);
    fields left None take ``solver.yaml``'s values."""

    time_step_s: float | None = None
    n_modes: int | None = None
    tolerance: float | None = None
    max_iterations: int | None = None

    def __post_init__(self) -> None:
        _fill_from_yaml(self, "solver.yaml")
        _set(self, "time_step_s", check_range("time_step_s (dt)", self.time_step_s, 0.0, 0.1))
        _set(self, "n_modes", check_range("n_modes", self.n_modes, 0.0, 200, integer=True))
        _set(self, "tolerance", check_range("tolerance", self.tolerance, 0.0))
        _set(self, "max_iterations", check_range("max_iterations", self.max_iterations, 0.0, 10_000, integer=True))


def _from_mapping(cls, data: Mapping[str, Any], source: str):
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: expected a mapping of {cls.__name__} fields, got {type(data).__name__}")
    allowed = {f.name for f in fields(cls)}
    unknown = set(data) - allowed
    if unknown:
        raise ParameterError(f"{source}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    return cls(**data)


def _load_yaml(path: Path) -> dict:
    """The mapping in a YAML file; ParameterError naming the file (and line) if unreadable or not a mapping."""
    try:
        with open(path, encoding="utf-8") as handle:
            data = safe_load(handle)  # duplicate keys refused (maglev_env.yaml_safe)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: {yaml_problem(exc)}") from exc
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # ValueError: a NUL in the path
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc) or type(exc).__name__
        raise ParameterError(f"cannot read YAML file {str(path)!r}: {why}") from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: expected a mapping of keys to values, got {type(data).__name__}")
    return data


def load_guideway(path: str | Path | None = None) -> GuidewayParams:
    """Guideway parameters from YAML (default ``configs/guideway.yaml``)."""
    if path is not None and not str(path).strip():
        raise ParameterError("guideway: the path is empty; give a YAML file (or leave it out for the default)")
    path = Path(path) if path else CONFIG_DIR / "guideway.yaml"
    data = _load_yaml(path)
    try:
        return _from_mapping(GuidewayParams, data, str(path))
    except ParameterError as exc:
        text = str(exc)
        raise ParameterError(text if str(path) in text else f"guideway {path}: {text}") from exc


def load_vehicle(name: str = DEFAULT_VEHICLE, path: str | Path | None = None) -> VehicleParams:
    """Vehicle ``name`` (e.g. "MG-1", "MG-2") from YAML (default ``configs/vehicles.yaml``)."""
    if isinstance(name, VehicleParams):
        return name
    path = Path(path) if path else CONFIG_DIR / "vehicles.yaml"
    table = _load_yaml(path)
    if not isinstance(name, str) or name not in table:
        raise ParameterError(f"vehicle must be one of {sorted(table)}, got {name!r}")
    return _from_mapping(VehicleParams, {"name": name, **table[name]}, f"{path}[{name}]")


def load_solver(path: str | Path | None = None, **overrides: Any) -> SolverParams:
    """Solver settings from YAML (default ``configs/solver.yaml``), with keyword overrides."""
    path = Path(path) if path else CONFIG_DIR / "solver.yaml"
    data = _load_yaml(path)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return _from_mapping(SolverParams, data, str(path))


def speed_m_s(speed_kmh: float, name: str = "speed_kmh") -> float:
    """Convert a validated speed in km/h (allowed (0, 1000]) to m/s."""
    return check_range(name, speed_kmh, 0.0, 1000.0) / 3.6
