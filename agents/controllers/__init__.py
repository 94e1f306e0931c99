"""The classic (and privileged) controllers and their registry: a controller's name -> the factory that builds it.

``make_classic(name, vehicle, config, kp=..., ki=..., kd=...)`` builds the controller ``name`` for one vehicle of
an env configuration (``maglev_env.core.EnvConfig``); every controller follows the ``Controller`` protocol of
``base`` (SB3's ``predict``). Rooms: ``base`` (protocol, plant scales, batch memory), ``pid`` (the paper's PID and
its Z-N tuning), ``gap_pid`` (the stabilising cascade, the score's reference), ``lqr`` (the LQG anchor), ``mpc`` (constrained MPC on the LQG design, OSQP), ``ltv_lqg`` (the causal time-varying LQG on the design model), ``oracle`` (the privileged, clairvoyant ceiling).
"""
from __future__ import annotations

from collections.abc import Callable

from maglev_env.params import ParameterError, VehicleParams

from .base import BatchController, Controller, PlantScales
from .gap_pid import GapPID, GapPIDGains, gap_pid_gains, linearized_gap_pid_matrix, linearized_gap_pid_poles
from .pid import ZNPID, PaperPID, prime_zn_cache, zn_result


def _paper_pid(scales: PlantScales, kp=None, ki=None, kd=None, **_config):
    if kp is None:
        raise ParameterError("kp is required for --controller paper-pid (ki and kd default to 0)")
    return PaperPID(scales, kp, ki or 0.0, kd or 0.0)


def _lqr(scales: PlantScales, **_gains):
    from .lqr import LQGController  # scipy's Riccati solvers load only when an LQR is built

    return LQGController.from_scales(scales)


def _mpc(scales: PlantScales, **_gains):
    from .mpc import MPCController  # osqp loads only when an MPC is built

    return MPCController.from_scales(scales)


def _ltv_lqg(scales: PlantScales, config=None, **_gains):
    from .ltv_lqg import LTVLQGController  # the time-varying model loads only when it is built

    if config is None:
        raise ParameterError("ltv-lqg is designed on the env's configuration: give config")
    return LTVLQGController(scales, config)


def _oracle(scales: PlantScales, **_gains):
    from .oracle import OracleController  # the time-varying model loads only when the ceiling is computed

    return OracleController()


#: name -> factory(scales, kp=None, ki=None, kd=None); only paper-pid reads the gains
REGISTRY: dict[str, Callable] = {
    "paper-pid": _paper_pid,
    "zn-pid": lambda scales, **_gains: ZNPID(scales),
    "gap-pid": lambda scales, **_gains: GapPID(scales),
    "lqr": _lqr,
    "mpc": _mpc,
    "ltv-lqg": _ltv_lqg,
    "oracle": _oracle,
}
#: controllers that read only the env's sensor observation (what a real vehicle has); ltv-lqg is model-based
#: (the guideway's design model and the rail's statistics) but causal: it too reads the observation only
CLASSIC = ("paper-pid", "zn-pid", "gap-pid", "lqr", "mpc", "ltv-lqg")
#: privileged controllers: they read the env's full state and know the episode in advance (``bind_env``);
#: their job is to bound what any causal controller can reach
PRIVILEGED = ("oracle",)
CONTROLLERS = CLASSIC + PRIVILEGED
#: the classic controllers a residual policy may add to (paper-pid needs hand-set gains; ltv-lqg keeps a per-episode
#: estimator the residual wrapper does not carry)
RESIDUAL_BASES = ("zn-pid", "gap-pid", "lqr", "mpc")


def make_classic(name: str, vehicle: VehicleParams, config, kp=None, ki=None, kd=None) -> Controller:
    """The classic controller ``name`` (one of ``CLASSIC``) for ``vehicle`` on the env ``config``."""
    if name not in REGISTRY:
        raise ParameterError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    return REGISTRY[name](PlantScales.from_config(vehicle, config), kp=kp, ki=ki, kd=kd, config=config)


__all__ = ["BatchController", "CLASSIC", "CONTROLLERS", "PRIVILEGED", "Controller", "GapPID", "GapPIDGains", "PaperPID", "PlantScales",
           "REGISTRY", "RESIDUAL_BASES", "ZNPID", "gap_pid_gains", "linearized_gap_pid_matrix",
           "linearized_gap_pid_poles", "make_classic", "prime_zn_cache", "zn_result"]
