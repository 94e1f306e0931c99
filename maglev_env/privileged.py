"""Privileged read access to an env's full physical state and to the plant of each episode.

For controllers that are *allowed* to know everything (the ``oracle`` of ``agents/controllers/oracle.py``, which bounds
what any controller can reach) and for tests. No real vehicle has this information: a controller meant for one
reads the observation only (docs/model.md §7).

Both functions take a ``MaglevTwoSpanEnv``, a ``MaglevTwoSpanVectorEnv`` or their ``MaglevCore`` (anything with
a ``core`` attribute, or the core itself) and return copies (writing to them changes nothing in the env).
``MaglevTwoSpanVectorEnv.full_state`` / ``plant_description`` are the same functions as methods.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernel as K
from .magnet import quadrature

#: a point magnet: the gap is read, and the load applied, at x = vt only. A distributed magnet reports its
#: footprint: offsets (m, along the track from its centre x) and weights of the point evaluations whose weighted
#: sum is its mean over the magnet (``magnet_footprint``).
POINT_FOOTPRINT = {"offsets_m": (0.0,), "weights": (1.0,)}


def magnet_footprint(magnet) -> dict:
    """The footprint of ``magnet`` (a ``maglev_env.magnet.Magnet``): its mean over [-l/2, l/2] with the kernel's
    own quadrature (``magnet.quadrature``: the points and weights of the modal load and the mean deflection
    that the solver steps with), so that a model built on it sees the beam exactly as the kernel does."""
    if magnet is None or not magnet.distributed:
        return dict(POINT_FOOTPRINT)
    offsets, weights = quadrature(magnet)
    return {"offsets_m": tuple(float(v) for v in offsets), "weights": tuple(float(v) for v in weights)}


@dataclass(frozen=True)
class RailTables:
    """The rail of one episode exactly as the kernel reads it (``kernel._irregularity_at``): rows j at
    x_j = x0_m + j dx_m (x0_m < 0 for a distributed magnet, whose tables are padded by l/2 for its entry and
    exit), linear interpolation, held at the end values outside. ``coil``: (n, 2) float32 (r, dr/dx) of the
    rail under the magnet (its mean over the magnet: the coil's and the force's gap); ``sensors``: (n, 2) the
    rail as the gap sensors see it (their mean; the same table for a point magnet), which the measured gap,
    its rate and the cost J read."""

    x0_m: float
    dx_m: float
    coil: np.ndarray
    sensors: np.ndarray


def vehicle_values(vp: np.ndarray) -> dict[str, float]:
    """The kernel's vehicle row ``vp`` (``kernel.VP_*``) by name, SI units: masses m1, m2 (kg), secondary
    suspension cv (N s/m), kv (N/m), magnet constant k0 (N m^2/Wb^2 per the kernel's flux unit), the coil's
    Gamma (Gamma0 + Kd), R0, nominal gap h0 (m), equilibrium flux0, weight p0 (N), speed (m/s), start x0 (m)."""
    return {"m1": float(vp[K.VP_M1]), "m2": float(vp[K.VP_M2]), "cv": float(vp[K.VP_CV]), "kv": float(vp[K.VP_KV]),
            "k0": float(vp[K.VP_K0]), "gamma_coil": float(vp[K.VP_GAMMA0] + vp[K.VP_KD]), "r0": float(vp[K.VP_R0]),
            "h0": float(vp[K.VP_H0]), "flux0": float(vp[K.VP_FLUX0]), "p0": float(vp[K.VP_P0]),
            "speed_m_s": float(vp[K.VP_SPEED]), "x0_m": float(vp[K.VP_X0])}


def _core(env: Any):
    return env.core if hasattr(env, "core") else env


def full_state(env: Any) -> dict[str, np.ndarray]:
    """The full physical state of every sub-env now (copies, SI units, batch-first):

    * ``q``: (N, 3, n_modes) modal coordinates, their rates and accelerations;
    * ``veh``: (N, 3, 3) vehicle DOFs (y1, y2, z = int (gamma0 - gamma) dt) as (value, rate, acceleration),
      so that the flux is gamma = ``vp[:, VP_FLUX0]`` - ``veh[:, 1, 2]``;
    * ``step_count`` (solver steps since the episode start), ``status`` (kernel.STATUS_NAMES), ``vext`` (the
      voltage held, V);
    * ``episodes_started``: per sub-env count of resets (changes when an episode restarts).
    """
    core = _core(env)
    b = core.batch
    return {"q": b.q.copy(), "veh": b.veh.copy(), "step_count": b.step_count.copy(), "status": b.status.copy(),
            "vext": b.vext.copy(), "episodes_started": core.episodes_started.copy()}


def plant_description(env: Any, i: int) -> dict[str, Any]:
    """What sub-env ``i``'s current episode is made of (copies): everything its future depends on beyond the
    state and the actions, the rail profile included (known in advance: a clairvoyant controller's input).

    * ``vp``: the kernel's vehicle row (``kernel.VP_*``: masses and weight of the loaded vehicle, K0, Gamma0,
      R0, h0, the equilibrium flux, speed m/s, start position);
    * ``modal``: (3, n_modes) modal mass, damping, stiffness (with the episode's guideway factors);
    * ``modes``: the ``modes.Modes`` of the guideway (shapes), ``guideway``: its ``GuidewayParams``;
    * ``dt_s``, ``control_substeps``;
    * ``action_zero_V`` (V at action 0) and ``delta_v_max_V`` (V per unit action; the env saturates at +-1);
    * ``vehicle``: the same vehicle row by name (``vehicle_values``), for models that must not index the kernel;
    * ``rail``: None on a smooth guideway, else the ``RailTables`` the kernel reads (entry padding included);
    * ``gap_footprint`` / ``load_footprint``: where the magnet reads the gap and loads the beam (the kernel's
      quadrature over the magnet; ``POINT_FOOTPRINT`` for the point magnet);
    * ``n_steps_limit``: the env's step limit (0: none), ``loss_gap_factor``.
    """
    core = _core(env)
    b = core.batch
    cfg = core.cfg
    rail = None
    if bool(b.irr_on[i]):
        table = b.irr[i]
        coil = table[:, 0:2].copy()
        rail = RailTables(float(b.params.irr_x0), float(b.irregularity_step_m), coil,
                          table[:, 2:4].copy() if table.shape[1] > 2 else coil)
    magnet = getattr(cfg, "magnet", None)
    footprint = magnet_footprint(magnet)
    return {"vp": b.vp[i].copy(), "modal": b.modal[i].copy(), "modes": b.modes, "guideway": b.guideway,
            "dt_s": float(b.solver.time_step_s), "control_substeps": int(cfg.control_substeps),
            "action_zero_V": float(core.ed[i, K.ED_V0]), "delta_v_max_V": float(core.ed[i, K.ED_DV]),
            "rail": rail, "gap_footprint": footprint, "load_footprint": footprint,
            "vehicle": vehicle_values(b.vp[i]),
            "crossing_x_m": float(b.guideway.length_m + (magnet.half_length_m if magnet is not None else 0.0)),
            "n_steps_limit": int(cfg.max_episode_steps or 0), "loss_gap_factor": float(cfg.loss_gap_factor)}
