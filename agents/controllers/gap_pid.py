"""``gap-pid``: a cascade that truly stabilises the magnet (docs/model.md §5), the benchmark's reference.

An outer PID on the measured gap sets a force, hence a flux reference; an inner loop cancels the coil's resistive
drop and drives the flux to it. ``linearized_gap_pid_poles`` gives the poles of its linearised closed loop (all
in the left half plane for MG-1 and MG-2, tested).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_env.linearization import linear_vehicle_coil_plant
from maglev_env.params import VehicleParams

from .base import BatchController, PlantScales


@dataclass(frozen=True)
class GapPIDGains:
    """Cascade gains. Outer: G_ref = p0 + M (w^2 dh + 2 zeta w h' + w^3/k_i int dh); inner: flux lag tau."""

    omega_rad_s: float
    zeta: float
    integral_ratio: float
    flux_time_constant_s: float
    mass_kg: float


def gap_pid_gains(vehicle: VehicleParams, control_period_s: float) -> GapPIDGains:
    """The documented tuning rule of ``GapPID`` from the vehicle's own parameters.

    * effective mass M = m1 + m2 (the whole vehicle at the low frequencies where the integral acts;
      above the secondary suspension's 0.5 Hz only m1 is moved, so the loop there is 3x faster);
    * outer natural frequency w = 4 x the suspension frequency sqrt(kv/m2) (13 rad/s), damping ratio 1;
      integral corner w/4;
    * inner flux-loop time constant tau = max(5 control periods, 10 ms): fast against the outer loop,
      slow enough that the coil's inductance stays within the env's default +-4 V0 supply.
    Chosen on a scan of (w, zeta, tau) over MG-1/MG-2 at 100-450 km/h: the smallest w that keeps
    max |h - h0|/h0 < 0.1 everywhere, since larger w shakes the carriage more.
    These keep every pole of the linearised closed loop in the left half plane for MG-1 and MG-2
    (``linearized_gap_pid_poles``); how close the voltage comes to the action range at the highest speeds is
    measured in docs/environment.md (the action).
    """
    suspension = math.sqrt(vehicle.suspension_stiffness_N_m / vehicle.carriage_mass_kg)
    omega = 4.0 * suspension
    return GapPIDGains(omega_rad_s=omega, zeta=1.0, integral_ratio=4.0,
                       flux_time_constant_s=max(5.0 * control_period_s, 0.01),
                       mass_kg=vehicle.wheelset_mass_kg + vehicle.carriage_mass_kg)


class GapPID(BatchController):
    """Gap feedback over an inner flux loop: stabilises the levitation (all linearised poles in the LHP)."""

    memory_shapes = {"integral": ()}

    def __init__(self, scales: PlantScales, gains: GapPIDGains | None = None):
        super().__init__()
        self.scales = scales
        self.gains = gains or gap_pid_gains(scales.vehicle, scales.control_period_s)

    def _act(self, obs, starts):
        s = self.scales
        v = s.vehicle
        g = self.gains
        sensed = s.sensors(obs)
        gap = sensed["gap_m"]
        gap_rate = sensed["gap_rate_m_s"]
        flux = sensed["current_A"] / gap
        dh = gap - v.nominal_gap_m
        z = self.memory["integral"]
        w = g.omega_rad_s
        force_ref = v.weight_N + g.mass_kg * (w * w * dh + 2.0 * g.zeta * w * gap_rate + w ** 3 / g.integral_ratio * z)
        flux_ref = np.sqrt(np.maximum(force_ref, 0.0) / v.coupling_factor)
        period = s.control_period_s
        gap_mid = gap + gap_rate * period / 2.0
        # inner loop: cancel the resistive drop R0 h gamma, then first-order flux response to flux_ref
        voltage = v.coil_resistance_ohm * gap_mid * flux + v.inductance_factor * (flux_ref - flux) / g.flux_time_constant_s
        self.memory["integral"] = z + dh * period
        return s.action(voltage)


def linearized_gap_pid_matrix(vehicle: VehicleParams, gains: GapPIDGains) -> np.ndarray:
    """Continuous-time closed-loop matrix of GapPID on a rigid rail, linearised at the nominal point.

    States: y1, y2, y1', y2', d gamma, int dh (dh = y1 on a rigid rail). The vehicle rows are the env's own
    linearisation (``maglev_env.linearization.linear_vehicle_coil_plant``, Eqs. 4-8); the inner loop replaces the
    coil row: it makes d gamma' = (d gamma_ref - d gamma)/tau exactly.
    """
    v = vehicle
    plant_A, _, _, _ = linear_vehicle_coil_plant(v)
    dG_dflux = 2.0 * v.weight_N / v.nominal_flux
    w, zeta, M, tau = gains.omega_rad_s, gains.zeta, gains.mass_kg, gains.flux_time_constant_s
    ki = w ** 3 / gains.integral_ratio
    # d gamma_ref = (M/dG_dflux) (w^2 y1 + 2 zeta w y1' + ki int)
    c = M / dG_dflux
    A = np.zeros((6, 6))
    A[:4, :5] = plant_A[:4]
    A[4, :] = [c * w * w / tau, 0.0, c * 2 * zeta * w / tau, 0.0, -1.0 / tau, c * ki / tau]
    A[5, 0] = 1.0
    return A


def linearized_gap_pid_poles(vehicle: VehicleParams, control_period_s: float = 1e-3) -> np.ndarray:
    return np.linalg.eigvals(linearized_gap_pid_matrix(vehicle, gap_pid_gains(vehicle, control_period_s)))
