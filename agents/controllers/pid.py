"""The paper's PID on the flux error and its Ziegler-Nichols tuning, as controllers of the harness.

* ``PaperPID``: the paper's PID on the flux error e = gamma0 - gamma (docs/model.md §5), in the exact static
  form ``V = [Gamma0 (V0 + Kp e + Ki int e) + Kd R0 h gamma] / (Gamma0 + Kd)``, evaluated at mid-period
  (``h + h' D/2``, ``int e + e D/2``) for the zero-order hold of period D.
* ``ZNPID``: ``PaperPID`` with the Z-N gains of ``maglev_env.tuning`` for the episode's vehicle and speed.

Each reads only the env's sensor observation, decoded to SI by ``maglev_env.observation.decode_sensors``.
"""
from __future__ import annotations

import numpy as np

from maglev_env.params import VehicleParams

from .base import BatchController, PlantScales


class PaperPID(BatchController):
    """The paper's PID on the flux error (Eq. 9), exact static form of docs/model.md §5, mid-period hold.

    Gains: Kp (V m/A), Ki (V/(A s) m), Kd (V s m/A), as in ``maglev tune``.
    """

    memory_shapes = {"integral": ()}

    def __init__(self, scales: PlantScales, kp: float, ki: float, kd: float):
        super().__init__()
        self.scales = scales
        self.gains = (float(kp), float(ki), float(kd))

    def gains_for(self, obs, starts):
        return self.gains

    def _act(self, obs, starts):
        s = self.scales
        v = s.vehicle
        kp, ki, kd = self.gains_for(obs, starts)
        period = s.control_period_s
        sensed = s.sensors(obs)
        gap = sensed["gap_m"]
        flux = sensed["current_A"] / gap
        e = v.nominal_flux - flux
        z = self.memory["integral"]
        gap_mid = gap + sensed["gap_rate_m_s"] * period / 2.0
        z_mid = z + e * period / 2.0
        g0 = v.inductance_factor
        voltage = (g0 * (v.nominal_voltage_V + kp * e + ki * z_mid) + kd * v.coil_resistance_ohm * gap_mid * flux) / (g0 + kd)
        self.memory["integral"] = z + e * period
        return s.action(voltage)


class ZNPID(PaperPID):
    """PaperPID with the Ziegler-Nichols gains tuned for the episode's vehicle and speed (cached).

    Where no K_cr exists (no Kp lets the vehicle cross: the high-speed end for MG-1, see docs/model.md §6 and
    ``maglev_env.tuning``) the gains of the nearest tunable speed of the same vehicle are used, and
    ``fallback_speeds`` records it.
    """

    def __init__(self, scales: PlantScales):
        super().__init__(scales, 0.0, 0.0, 0.0)
        self.memory_shapes = {"integral": (), "kp": (), "ki": (), "kd": ()}
        self.fallback_speeds: dict[float, float] = {}

    def gains_for(self, obs, starts):
        for i in np.flatnonzero(starts):
            speed = round(float(self.scales.sensors(obs[i:i + 1])["speed_kmh"][0]), 2)
            kp, ki, kd = self.zn_gains(speed)
            self.memory["kp"][i], self.memory["ki"][i], self.memory["kd"][i] = kp, ki, kd
        return self.memory["kp"], self.memory["ki"], self.memory["kd"]

    def zn_gains(self, speed_kmh: float) -> tuple[float, float, float]:
        result = zn_result(self.scales.vehicle, speed_kmh)
        if result.feasible:
            return result.gains
        for delta in np.arange(5.0, 400.0, 5.0):  # nearest tunable speed, below first (it is the usual side)
            for candidate in (speed_kmh - delta, speed_kmh + delta):
                if 0.0 < candidate <= 1000.0:
                    alt = zn_result(self.scales.vehicle, round(candidate, 2))
                    if alt.feasible:
                        self.fallback_speeds[speed_kmh] = candidate
                        return alt.gains
        raise RuntimeError(f"no tunable speed near {speed_kmh} km/h for {self.scales.vehicle.name}")


_ZN_CACHE: dict = {}  # (VehicleParams, speed_kmh) -> ZNResult, filled by zn_result / prime_zn_cache


def zn_result(vehicle: VehicleParams, speed_kmh: float):
    """Z-N tuning of ``vehicle`` at ``speed_kmh``, computed once per process (and kept on disk across runs:
    ``zn_cache``)."""
    from . import zn_cache

    key = (vehicle, float(speed_kmh))
    if key not in _ZN_CACHE:
        result = zn_cache.load("tune", vehicle, speed_kmh)
        if result is None:
            from maglev_env.tuning import tune

            result = tune(vehicle, speed_kmh)
            zn_cache.store("tune", vehicle, speed_kmh, result)
        _ZN_CACHE[key] = result
    return _ZN_CACHE[key]


def prime_zn_cache(vehicle: VehicleParams, speeds_kmh) -> None:
    """Tune every missing speed in one batched search (a benchmark sweep does not re-tune one by one); speeds the
    disk cache holds from an earlier batched search are taken from it."""
    from maglev_env.tuning import tune_many

    from . import zn_cache

    todo = [s for s in dict.fromkeys(round(float(s), 2) for s in speeds_kmh) if (vehicle, s) not in _ZN_CACHE]
    for s in list(todo):
        stored = zn_cache.load("tune_many", vehicle, s)
        if stored is not None:
            _ZN_CACHE[(vehicle, s)] = stored
            todo.remove(s)
    if todo:
        for speed, result in zip(todo, tune_many([vehicle] * len(todo), todo)):
            _ZN_CACHE[(vehicle, speed)] = result
            zn_cache.store("tune_many", vehicle, speed, result)
