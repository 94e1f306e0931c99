"""The classic (and privileged) controllers and their registry, a table of records (``registry``).

``make_classic(name, vehicle, config, kp=..., ki=..., kd=...)`` builds the controller ``name`` for one vehicle of
an env configuration (``maglev_env.core.EnvConfig``); every controller follows the ``Controller`` protocol of
``base`` (SB3's ``predict``). ``REGISTRY`` maps a name to its ``ControllerRecord`` (factory, kind, needs, residual
base, benchmark); ``CLASSIC``, ``PRIVILEGED``, ``RESIDUAL_BASES`` and the benchmark's groups are derived from it.
Rooms: ``base`` (protocol, plant scales, batch memory), ``pid`` (the paper's PID and its Z-N tuning), ``gap_pid``
(the stabilising cascade, the score's reference), ``lqr`` (the LQG anchor), ``mpc`` (constrained MPC on the LQG
design, OSQP), ``ltv_lqg`` (the causal time-varying LQG on the design model), ``oracle`` (the privileged,
clairvoyant ceiling), ``registry`` (the records).
"""
from __future__ import annotations

from .base import BatchController, Controller, PlantScales
from .gap_pid import GapPID, GapPIDGains, gap_pid_gains, linearized_gap_pid_matrix, linearized_gap_pid_poles
from .pid import ZNPID, PaperPID, prime_zn_cache, zn_result
from .registry import (
    ANCHOR_CONTROLLERS,
    BENCHMARK_CONTROLLERS,
    CEILING_CONTROLLER,
    CLASSIC,
    CONTROLLERS,
    GAIN_CONTROLLERS,
    KINDS,
    PRIVILEGED,
    RECORDS,
    REGISTRY,
    RESIDUAL_BASES,
    ControllerRecord,
    controller_help,
    controller_record,
    make_classic,
)

__all__ = ["ANCHOR_CONTROLLERS", "BENCHMARK_CONTROLLERS", "BatchController", "CEILING_CONTROLLER", "CLASSIC",
           "CONTROLLERS", "Controller", "ControllerRecord", "GAIN_CONTROLLERS", "GapPID", "GapPIDGains", "KINDS",
           "PRIVILEGED", "PaperPID", "PlantScales", "RECORDS", "REGISTRY", "RESIDUAL_BASES", "ZNPID",
           "controller_help", "controller_record", "gap_pid_gains", "linearized_gap_pid_matrix",
           "linearized_gap_pid_poles", "make_classic", "prime_zn_cache", "zn_result"]
