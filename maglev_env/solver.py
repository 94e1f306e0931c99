"""Batch-first vehicle-guideway solver around the compiled kernel, and the paper's PID solver (Eqs. 11-15).

``SystemBatch`` holds N independent vehicle-guideway systems (each its own vehicle, speed, gains,
guideway stiffness/damping factors) and advances them through ``kernel.advance_*``. The env, the vector
env and the paper solver all go through it: there is one copy of the physics.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import compile_notice, threads
from . import kernel as K
from .linearization import equilibrium_flux, vehicle_tangent_inverse
from .magnet import Magnet, averaged_tables, quadrature, table_padding
from .modes import Modes, guideway_modes
from .params import (
    GuidewayParams,
    ParameterError,
    SolverParams,
    VehicleParams,
    check_range,
    load_guideway,
    load_solver,
    load_vehicle,
    speed_m_s,
)

_NO_STEP = np.zeros(0, dtype=np.bool_)   # Inputs of a pure physics advance: no action, no noise
_NO_ACTION = np.zeros(0)
_NO_NOISE = np.zeros((0, 5))

CSV_COLUMNS = ["t", "x", "gap", "y1", "y2", "y1_acc", "y2_acc", "e", "current", "voltage", "mid1_acc",
               "mid2_acc"]
_CSV_CHANNELS = [K.R_T, K.R_X, K.R_GAP, K.R_Y1, K.R_Y2, K.R_ACC1, K.R_ACC2, K.R_E, K.R_CURRENT,
                 K.R_VOLTAGE, K.R_MID1, K.R_MID2]


def _vehicle_row(vehicle: VehicleParams, gains: Sequence[float], speed: float, x0: float = 0.0,
                 moving_force: bool = False, loaded: VehicleParams | None = None) -> np.ndarray:
    """Kernel parameter row; ``loaded`` (payload) changes the masses and weight, not the magnet."""
    loaded = loaded or vehicle
    row = np.empty(K.N_VP)
    row[K.VP_M1] = loaded.wheelset_mass_kg
    row[K.VP_M2] = loaded.carriage_mass_kg
    row[K.VP_CV] = vehicle.suspension_damping_Ns_m
    row[K.VP_KV] = vehicle.suspension_stiffness_N_m
    row[K.VP_K0] = vehicle.coupling_factor
    row[K.VP_GAMMA0] = vehicle.inductance_factor
    row[K.VP_R0] = vehicle.coil_resistance_ohm
    row[K.VP_H0] = vehicle.nominal_gap_m
    row[K.VP_P0] = loaded.weight_N
    row[K.VP_FLUX0] = equilibrium_flux(loaded.weight_N, vehicle.coupling_factor)  # Eq. 6
    row[K.VP_KP], row[K.VP_KI], row[K.VP_KD] = gains
    row[K.VP_SPEED] = speed
    row[K.VP_X0] = x0
    row[K.VP_MOVING_FORCE] = 1.0 if moving_force else 0.0
    row[K.VP_LOSS_GAP] = 0.0  # the paper solver runs on past a large gap; the env sets its factor (core.py)
    return row


def check_gains(kp: float, ki: float, kd: float) -> tuple[float, float, float]:
    return (check_range("kp", kp, 0.0, low_open=False), check_range("ki", ki, 0.0, low_open=False),
            check_range("kd", kd, 0.0, low_open=False))


def kernel_params(modes: Modes, guideway: GuidewayParams, solver: SolverParams, n_systems: int,
                  irregularity_points: int = 0, irregularity_step_m: float = 1.0,
                  magnet: Magnet | None = None) -> K.Params:
    """The kernel's ``Params`` of a batch: the solver settings, zeroed per-system rows (filled by
    ``SystemBatch.configure``), the mode-shape constants of ``modes`` and irregularity tables of
    ``irregularity_points`` points at the step ``irregularity_step_m`` (all off: a smooth guideway), for the
    point magnet or a distributed ``magnet`` (its quadrature, and rail tables padded for its entry and exit
    with the sensors' channels beside the magnet's)."""
    n, nm = n_systems, modes.n
    magnet = magnet or Magnet()
    mag_off, mag_w = quadrature(magnet)
    pad = table_padding(magnet, irregularity_step_m) if irregularity_points else 0
    channels = 4 if magnet.distributed else 2
    a = modes.lam * math.pi
    L = guideway.span_length_m
    mids = [0.5 * L, 1.5 * L] if guideway.n_spans == 2 else [0.5 * L, 0.5 * L]
    return K.Params(dt_s=solver.time_step_s, tol=solver.tolerance, max_iter=solver.max_iterations,
                    vp=np.zeros((n, K.N_VP)), kinv_v=np.zeros((n, 3, 3)), modal=np.zeros((n, 3, nm)),
                    keq_inv_q=np.zeros((n, nm)), kind=modes.kind.astype(np.int64), a=a,
                    sin_a=np.where(modes.kind == 1, np.sin(a), 0.0), denom=1.0 - np.exp(-2.0 * a),
                    span_m=guideway.span_length_m, length_m=guideway.length_m,
                    phi_mid=np.ascontiguousarray(modes.shape(np.array(mids)).T),  # (2, n_modes)
                    resid_w=1.0 / modes.norm_m,  # Eq. 23's modal equations are per unit int phi^2
                    # float32: r to ~1e-10 m, and half the memory traffic of the per-step lookup
                    irr=np.zeros((n, max(2, irregularity_points + 2 * pad), channels), dtype=np.float32),
                    irr_x0=-pad * irregularity_step_m if pad else 0.0,
                    irr_inv_dx=1.0 / irregularity_step_m, irr_on=np.zeros(n, dtype=np.bool_),
                    mag_off=mag_off, mag_w=mag_w, mag_exit_m=guideway.length_m + magnet.half_length_m,
                    mag_reach_m=float(np.abs(mag_off).max()),
                    mag_ct=(mag_w[:, None] * np.cos(np.outer(mag_off, a) / L)).sum(axis=0),
                    mag_ch=(mag_w[:, None] * np.cosh(np.outer(mag_off, a) / L)).sum(axis=0))


def _container_views(*containers: tuple[str, tuple[str, ...]]):
    """Read-only attributes ``obj.<field>`` for the fields of the named containers (``obj.state.q`` as
    ``obj.q``): the containers are the one place that holds the arrays."""
    def add(cls):
        for attr, names in containers:
            for name in names:
                setattr(cls, name, property(lambda self, a=attr, n=name: getattr(getattr(self, a), n)))
        return cls
    return add


_SYSTEM_ROWS = ("vp", "kinv_v", "modal", "keq_inv_q", "irr", "irr_on")  # per-system fields of kernel.Params


@_container_views(("state", K.State._fields), ("records", K.Records._fields), ("params", _SYSTEM_ROWS))
class SystemBatch:
    """N independent vehicle-guideway systems advanced together by the compiled kernel.

    Parameters
    ----------
    n_systems: batch size N.
    guideway, solver: shared guideway geometry/mode shapes and solver settings.
    record_steps: rows reserved per system for the time history (0: none).
    record_modal: also record the modal accelerations (for the guideway acceleration envelope).
    irregularity_points, irregularity_step_m: size and step (m) of the per-system irregularity tables
    (``set_irregularity``; docs/model.md §1); 0 points: a smooth guideway only.
    magnet: a ``magnet.Magnet`` (None: the paper's point magnet); a distributed one starts each run with
    its front at x = 0 (centre at -l/2) and ends it when its rear leaves x = 2L.

    The arrays live in the kernel's containers ``params`` (``kernel.Params``), ``state`` (``kernel.State``)
    and ``records`` (``kernel.Records``); their fields are also readable as attributes (``batch.q``).
    ``copy_state``/``restore_state`` copy everything a system's future depends on.
    """

    def __init__(self, n_systems: int, guideway: GuidewayParams | None = None,
                 solver: SolverParams | None = None, record_steps: int = 0, record_modal: bool = False,
                 irregularity_points: int = 0, irregularity_step_m: float = 1.0, magnet: Magnet | None = None):
        self.magnet = magnet or Magnet()
        self.n = check_range("n_systems", n_systems, 0, 10_000_000, integer=True)
        self.guideway = guideway or load_guideway()
        self.solver = solver or load_solver()
        self.modes: Modes = guideway_modes(self.guideway, self.solver.n_modes)
        nm = self.modes.n
        n = self.n
        self.irregularity_points = check_range("irregularity_points", irregularity_points, 0, 100_000_000,
                                               integer=True, low_open=False)
        self.irregularity_step_m = check_range("irregularity_step_m", irregularity_step_m, 0.0)
        self.params = kernel_params(self.modes, self.guideway, self.solver, n, self.irregularity_points,
                                    self.irregularity_step_m, self.magnet)
        self.state = K.State(q=np.zeros((n, 3, nm)), veh=np.zeros((n, 3, 3)),
                             step_count=np.zeros(n, dtype=np.int64), status=np.zeros(n, dtype=np.int64),
                             vext=np.zeros(n), summary=np.zeros((n, K.N_SUMMARY)), meas=np.zeros((n, K.N_MEAS)))
        self.records = K.Records(np.zeros((n, record_steps, K.N_REC)),
                                 np.zeros((n, record_steps if record_modal else 0, nm)))
        self._entries: dict = {}  # compiled entry points of the drivers, by driver (``kernel.entry_point``)
        self.vehicles: list[VehicleParams | None] = [None] * self.n
        self.configured = np.zeros(self.n, dtype=bool)
        self._setup_cache: dict = {}

    @property
    def phi_mid(self) -> np.ndarray:
        """phi_n at the two mid-spans, shape (2, n_modes)."""
        return self.params.phi_mid

    # ---- set-up ------------------------------------------------------------------------------------
    def configure(self, index: int, vehicle: VehicleParams, speed_m_s_: float,
                  gains: Sequence[float] = (0.0, 0.0, 0.0), stiffness_factor: float = 1.0,
                  damping_factor: float = 1.0, start_position_m: float = 0.0,
                  moving_force: bool = False, carriage_mass_factor: float = 1.0) -> None:
        """Set system ``index``'s vehicle, speed (m/s), PID gains and guideway EI/damping factors.

        ``start_position_m`` and ``speed_m_s_ = 0`` hold the vehicle at one point (static checks);
        ``moving_force`` replaces the magnet force on the beam by the constant p0 (Fryba's model).
        ``carriage_mass_factor`` scales the carriage mass (payload) while the magnet (K0, Gamma0) stays
        the nominal vehicle's: the run starts in the loaded static equilibrium, flux sqrt(p0'/K0).
        """
        check_range("speed (m/s)", speed_m_s_, 0.0, low_open=False)
        if start_position_m != 0.0:
            check_range("start_position_m", start_position_m, 0.0, self.guideway.length_m, low_open=False)
        # keyed by the vehicle's identity (hashing a frozen dataclass hashes all its fields, on every reset);
        # the entry keeps the vehicle, so the id cannot be reused while the entry lives
        key = (id(vehicle), tuple(gains), float(stiffness_factor), float(damping_factor), bool(moving_force),
               float(carriage_mass_factor))
        cached = self._setup_cache.get(key)
        if cached is None or cached[4] is not vehicle:
            # what depends only on the key (the env resets thousands of episodes with the same few keys)
            check_range("stiffness_factor", stiffness_factor, 0.0)
            check_range("damping_factor", damping_factor, 0.0, low_open=False)
            checked = check_gains(*gains)
            dt = self.solver.time_step_s
            md = self.modes
            loaded = vehicle.with_payload(carriage_mass_factor) if carriage_mass_factor != 1.0 else vehicle
            mass = md.modal_mass_kg
            damping = md.modal_damping_Ns_m * damping_factor
            stiffness = md.modal_stiffness_N_m * stiffness_factor
            cached = (_vehicle_row(vehicle, checked, 0.0, 0.0, moving_force, loaded),
                      vehicle_tangent_inverse(vehicle, checked, dt, loaded),
                      np.array([mass, damping, stiffness]),
                      1.0 / (4.0 / dt ** 2 * mass + 2.0 / dt * damping + stiffness),
                      vehicle)
            if len(self._setup_cache) > 4096:
                self._setup_cache.clear()
            self._setup_cache[key] = cached
        row, kinv, modal, keq_inv, _ = cached
        self.vehicles[index] = vehicle
        self.vp[index] = row
        self.vp[index, K.VP_SPEED] = speed_m_s_
        self.vp[index, K.VP_X0] = start_position_m - self.magnet.half_length_m
        self.kinv_v[index] = kinv
        self.modal[index] = modal
        self.keq_inv_q[index] = keq_inv
        # V_ext of the paper's loop is V0 = R0 i0 (nominal); the loaded equilibrium needs R0 h0 flux0
        self.vext[index] = vehicle.nominal_voltage_V
        self.configured[index] = True
        self.reset_state(index)

    def reset_state(self, index) -> None:
        """Initial state (docs/model.md §1): beam at rest, vehicle at x = 0 in static equilibrium."""
        self.q[index] = 0.0
        self.veh[index] = 0.0
        self.step_count[index] = 0
        self.status[index] = K.RUNNING
        vp = self.vp[index]
        self.summary[index] = 0.0
        self.summary[index, K.S_MIN_GAP] = vp[K.VP_H0]
        # read-out of the initial state (static equilibrium on the undeflected beam), without a kernel call
        meas = np.zeros(K.N_MEAS)
        meas[K.M_GAP] = vp[K.VP_H0]
        meas[K.M_GAP_COIL] = vp[K.VP_H0]
        meas[K.M_FLUX] = vp[K.VP_FLUX0]
        meas[K.M_CURRENT] = vp[K.VP_FLUX0] * vp[K.VP_H0]
        meas[K.M_X] = vp[K.VP_X0]
        meas[K.M_VOLTAGE] = self.vext[index]
        self.meas[index] = meas
        if self.rec.shape[1]:
            self.rec[index] = np.nan
        if self.rec_qdd.shape[1]:
            self.rec_qdd[index] = np.nan

    def set_irregularity(self, index: int, r_m: np.ndarray | None, drdx: np.ndarray | None = None) -> None:
        """Put the rail profile r_m[i], drdx[i] at x_i = i ``irregularity_step_m`` under system ``index``
        (None: a smooth guideway) and start its vehicle on it (docs/model.md §1): y1 = y2 = r(0) and
        y1' = y2' = v dr/dx(0), the static equilibrium moved with the rail, so the gap starts at h0 and
        the gap rate at 0. Call after ``configure``/``reset_state``.
        """
        if r_m is None:
            self.irr_on[index] = False
            return
        if self.irregularity_points == 0 or r_m.shape != (self.irregularity_points,) or drdx.shape != r_m.shape:
            raise ValueError(f"r_m and drdx must have shape ({self.irregularity_points},) (the batch's "
                             f"irregularity_points), got {np.shape(r_m)} and {np.shape(drdx)}")
        if self.magnet.distributed:
            tables = averaged_tables(r_m, drdx, self.irregularity_step_m, self.magnet)
            for c, t in enumerate(tables):
                self.irr[index, :, c] = t
        else:
            self.irr[index, :, 0] = r_m
            self.irr[index, :, 1] = drdx
        self.irr_on[index] = True
        speed = self.vp[index, K.VP_SPEED]
        # the start position is at or before the table's first point: the kernel reads row 0 there
        r0, slope0 = float(self.irr[index, 0, 0]), float(self.irr[index, 0, 1])  # as the kernel reads them
        self.veh[index, 0, K.Y1] = self.veh[index, 0, K.Y2] = r0
        self.veh[index, 1, K.Y1] = self.veh[index, 1, K.Y2] = speed * slope0
        c = 2 if self.magnet.distributed else 0
        self.meas[index, K.M_IRR] = float(self.irr[index, 0, c])
        if self.magnet.distributed:   # the sensors' read-out of the start (the gap the controller sees)
            self.meas[index, K.M_GAP] = self.vp[index, K.VP_H0] + r0 - float(self.irr[index, 0, c])

    # ---- stepping ----------------------------------------------------------------------------------
    def advance(self, n_steps: int, voltage_V: np.ndarray | float | None = None, rec_offset: int = 0) -> None:
        """Advance every running system by ``n_steps`` solver steps (voltage held, zero-order hold).

        ``voltage_V``: applied coil voltage per system (open-plant mode, gains 0); ``None`` keeps the
        nominal V0 of each system (the paper's closed loop when its gains are set).
        """
        if not self.configured.all():
            raise RuntimeError("configure() every system before advancing")
        if voltage_V is not None:
            K.apply_voltages(np.broadcast_to(np.asarray(voltage_V, dtype=np.float64), (self.n,)).copy(),
                             self.params, self.state)
        self.call(K.Inputs(int(n_steps), int(rec_offset), _NO_STEP, _NO_ACTION, _NO_NOISE))

    def call(self, inputs: K.Inputs, task: K.Task | None = None, settings: K.TaskSettings | None = None) -> int:
        """One kernel call (``kernel.run_serial`` or ``run_parallel``, as ``threads.use_parallel`` picks).

        The argument types are fixed by construction (``inputs`` from ``advance`` or ``core.MaglevCore.run``,
        which make its arrays C-contiguous of the kernel's dtypes), so the compiled entry point is called
        directly after the first call (``kernel.entry_point``). Returns -1, or, with a ``task``, the first system
        given a non-finite action, in which case nothing was run.
        """
        driver = K.run_parallel if threads.use_parallel(self.n) else K.run_serial
        key = (driver, task is None)
        entry = self._entries.get(key)
        args = (inputs, self.params, self.state, self.records, task, settings)
        if entry is None:
            compile_notice.announce(driver, args, "paper solver" if task is None else "env step")
            bad = driver(*args)
            self._entries[key] = K.entry_point(driver, args)
            return bad
        return entry(*args)

    def copy_state(self) -> dict[str, np.ndarray]:
        """Copies of the arrays a system's future depends on: ``state`` and the per-system rows of
        ``params`` (records are outputs and are not copied)."""
        out = {f"state.{name}": value.copy() for name, value in self.state._asdict().items()}
        out.update({f"params.{name}": getattr(self.params, name).copy() for name in _SYSTEM_ROWS})
        out["configured"] = self.configured.copy()
        return out

    def restore_state(self, saved: dict[str, np.ndarray]) -> None:
        """Write ``copy_state``'s arrays back in place."""
        for key, value in saved.items():
            owner, _, name = key.rpartition(".")
            target = self.configured if key == "configured" else getattr(getattr(self, owner), name)
            target[...] = value

    # ---- measurements (computed by the kernel at the end of every advance call) ---------------------
    def refresh(self) -> None:
        """Recompute the sensor read-out ``meas`` without advancing (after configure/reset)."""
        self.advance(0)

    @property
    def time_s(self) -> np.ndarray:
        return self.step_count * self.solver.time_step_s

    @property
    def position_m(self) -> np.ndarray:
        return self.meas[:, K.M_X]

    def gap_m(self) -> np.ndarray:
        """h = h0 + y1 - u(x) under the magnet (m)."""
        return self.meas[:, K.M_GAP]

    def gap_rate_m_s(self) -> np.ndarray:
        """dh/dt along the path = y1' - (u_t + v u_x) (m/s)."""
        return self.meas[:, K.M_GAP_RATE]

    def flux(self) -> np.ndarray:
        """gamma = i/h (A/m)."""
        return self.meas[:, K.M_FLUX]


@dataclass
class SimulationResult:
    """One crossing of the paper's solver: the time history (SI units) and its summary."""

    columns: dict[str, np.ndarray]
    status: str
    summary: dict[str, float]
    speed_kmh: float
    vehicle: VehicleParams
    gains: tuple[float, float, float]
    modal_acc: np.ndarray | None = None

    @property
    def crossed(self) -> bool:
        return self.status == "crossed"

    def write_csv(self, path) -> None:
        """The CSV_COLUMNS as CSV, written under a temporary name and renamed: never a half-written file; an error
        (a full disk) names ``path`` (``maglev_env.files.atomic_path``)."""
        from .files import atomic_path

        data = np.column_stack([self.columns[c] for c in CSV_COLUMNS])
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.10g")


def _summary_dict(row: np.ndarray, h0: float) -> dict[str, float]:
    n = max(row[K.S_N_STEPS], 1.0)
    return {
        "min_gap": float(row[K.S_MIN_GAP]),
        "max_gap_dev": float(row[K.S_MAX_GAP_DEV] / h0),
        "rms_gap_err": float(math.sqrt(row[K.S_SUM_GAP_ERR2] / n)),
        "max_acc_wheel": float(row[K.S_MAX_ACC1]),
        "max_acc_carriage": float(row[K.S_MAX_ACC2]),
        "max_mid1_acc": float(row[K.S_MAX_MID1]),
        "max_mid2_acc": float(row[K.S_MAX_MID2]),
        "n_unconverged": int(row[K.S_N_UNCONVERGED]),
        "max_iterations_used": int(row[K.S_MAX_ITER]),
        "n_steps": int(row[K.S_N_STEPS]),
    }


def crossing_steps(length_m: float, speed: float, dt_s: float) -> int:
    """Solver steps until the vehicle has left the guideway (x >= length)."""
    return int(math.ceil(length_m / (speed * dt_s) - 1e-9)) + 1


MAX_RECORD_BYTES = 4 * 1024 ** 3  # the largest time history a run may allocate (4 GiB, float64)


def check_record_memory(n_systems: int, steps: int, channels: int, speed_kmh: float, dt_s: float) -> int:
    """Bytes of a recorded time history (systems x steps x channels x 8); ParameterError above MAX_RECORD_BYTES.

    Called before anything is allocated, so that a legal but tiny speed or time step (0.001 km/h, dt = 1e-9 s)
    is refused with the figure instead of a MemoryError after numpy tries to reserve hundreds of GiB.
    """
    need = int(n_systems) * int(steps) * int(channels) * 8
    if need > MAX_RECORD_BYTES:
        raise ParameterError(
            f"speed_kmh / dt: a crossing at {speed_kmh:g} km/h with dt = {dt_s:g} s takes {steps:,} steps; its "
            f"time history ({n_systems} x {steps:,} steps x {channels} channels x 8 B) would need "
            f"{need / 1024 ** 3:,.1f} GiB, more than the {MAX_RECORD_BYTES / 1024 ** 3:g} GiB allowed: raise the "
            f"speed or dt")
    return need


def simulate_batch(vehicles: Sequence[VehicleParams | str], speeds_kmh: Sequence[float],
                   gains: Sequence[Sequence[float]], guideway: GuidewayParams | None = None,
                   solver: SolverParams | None = None, record: bool = False,
                   record_modal: bool = False) -> tuple[SystemBatch, list[dict]]:
    """Run N crossings of the paper's closed loop (PID inside, Eqs. 11-15) in one batched call.

    Every argument is broadcast to the longest of ``vehicles``, ``speeds_kmh``, ``gains``.
    Returns the batch (its ``rec`` holds the time histories when ``record``) and one summary per system.
    """
    n = max(len(vehicles), len(speeds_kmh), len(gains))

    def pick(seq, i):
        return seq[i] if len(seq) > 1 else seq[0]

    guideway = guideway or load_guideway()
    solver = solver or load_solver()
    vehicles = [load_vehicle(v) if isinstance(v, str) else v for v in vehicles]
    speeds = [speed_m_s(s) for s in speeds_kmh]
    steps = max(crossing_steps(guideway.length_m, pick(speeds, i), solver.time_step_s) for i in range(n))
    if record:
        channels = K.N_REC + (solver.n_modes if record_modal else 0)
        check_record_memory(n, steps, channels, min(speeds) * 3.6, solver.time_step_s)
    batch = SystemBatch(n, guideway, solver, record_steps=steps if record else 0, record_modal=record_modal)
    for i in range(n):
        batch.configure(i, pick(vehicles, i), pick(speeds, i), pick(gains, i))
    batch.advance(steps)
    summaries = []
    for i in range(n):
        s = _summary_dict(batch.summary[i], batch.vp[i, K.VP_H0])
        s["status"] = K.STATUS_NAMES[int(batch.status[i])]
        s["crossed"] = s["status"] == "crossed"
        summaries.append(s)
    return batch, summaries


def simulate(vehicle: VehicleParams | str = "MG-1", speed_kmh: float = 150.0,
             gains: Sequence[float] = (0.0, 0.0, 0.0), guideway: GuidewayParams | None = None,
             solver: SolverParams | None = None, record_modal: bool = False) -> SimulationResult:
    """One crossing of the paper's PID-controlled vehicle (the ``maglev simulate`` command)."""
    vehicle = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    gains = check_gains(*gains)
    batch, summaries = simulate_batch([vehicle], [speed_kmh], [gains], guideway, solver, record=True,
                                      record_modal=record_modal)
    n_rows = int(batch.step_count[0])
    rec = batch.rec[0, :n_rows]
    columns = {name: rec[:, ch].copy() for name, ch in zip(CSV_COLUMNS, _CSV_CHANNELS)}
    for name, ch in (("flux", K.R_FLUX), ("z", K.R_Z), ("e_dot", K.R_EDOT), ("y1_vel", K.R_Y1D),
                     ("y2_vel", K.R_Y2D), ("u_magnet", K.R_U), ("iterations", K.R_ITER)):
        columns[name] = rec[:, ch].copy()
    modal_acc = batch.rec_qdd[0, :n_rows].copy() if record_modal else None
    return SimulationResult(columns, summaries[0]["status"], summaries[0], float(speed_kmh), vehicle,
                            tuple(gains), modal_acc)
