"""The controllers as a table of records: every list, help text and benchmark group is derived from ``RECORDS``.

A ``ControllerRecord`` says what a controller is and what the tools may do with it:

* ``kind``: ``"sensor-only"`` (reads the env's sensor observation, nothing else), ``"model-based causal"``
  (reads the observation only, but is designed on a model of the plant and the rail: the env's configuration),
  or ``"privileged"`` (reads the env's full state and knows the episode in advance: the harness binds it to the
  env it controls, ``bind_env``; its job is to bound what any causal controller can reach);
* ``needs``: what its factory takes beside the plant's scales: ``"config"`` (the env's ``EnvConfig``), ``"gains"``
  (hand-set ``kp``, ``ki``, ``kd``); a factory is given only what its record names;
* ``residual_base``: whether a residual policy may add to it (explicit: a new controller is not one by default);
* ``in_benchmark``: whether ``maglev benchmark`` runs it; ``anchor``: whether the benchmark's probability of
  improvement is reported against it;
* ``prepare(vehicle, speeds_kmh)``: optional work batched over a sweep before the controller is built (zn-pid:
  one Z-N search for every speed).

Adding a controller is one record here; ``CLASSIC``, ``PRIVILEGED``, ``RESIDUAL_BASES``, ``CONTROLLERS``,
``BENCHMARK_CONTROLLERS``, ``ANCHOR_CONTROLLERS``, ``CEILING_CONTROLLER`` and the command line's help follow.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from maglev_env.params import ParameterError, VehicleParams

from .base import Controller, PlantScales
from .gap_pid import GapPID
from .pid import ZNPID, PaperPID, prime_zn_cache

SENSOR_ONLY = "sensor-only"
MODEL_BASED_CAUSAL = "model-based causal"
PRIVILEGED_KIND = "privileged"
KINDS = (SENSOR_ONLY, MODEL_BASED_CAUSAL, PRIVILEGED_KIND)
NEEDS = ("config", "gains")


@dataclass(frozen=True)
class ControllerRecord:
    """One controller of the registry (module docstring)."""

    name: str
    factory: Callable[..., Controller]
    kind: str
    summary: str
    needs: tuple[str, ...] = ()
    residual_base: bool = False
    in_benchmark: bool = False
    anchor: bool = False
    prepare: Callable[[VehicleParams, list], None] | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"controller {self.name}: kind must be one of {KINDS}, got {self.kind!r}")
        if set(self.needs) - set(NEEDS):
            raise ValueError(f"controller {self.name}: needs must be among {NEEDS}, got {self.needs!r}")
        if self.residual_base and self.kind == PRIVILEGED_KIND:
            raise ValueError(f"controller {self.name}: a privileged controller cannot be a residual base")

    @property
    def privileged(self) -> bool:
        """Whether it reads the env's state (the harness binds it to the env: ``bind_env``)."""
        return self.kind == PRIVILEGED_KIND

    def build(self, vehicle: VehicleParams, config, gains: dict | None = None) -> Controller:
        """The controller for ``vehicle`` on the env ``config``; ``gains`` (kp, ki, kd) only where it needs them."""
        given = {k: v for k, v in (gains or {}).items() if v is not None}
        if given and "gains" not in self.needs:
            raise ParameterError(f"--kp/--ki/--kd only apply to a controller that takes gains "
                                 f"({', '.join(GAIN_CONTROLLERS)}), not {self.name}")
        kwargs = {}
        if "config" in self.needs:
            kwargs["config"] = config
        if "gains" in self.needs:
            kwargs.update(kp=given.get("kp"), ki=given.get("ki"), kd=given.get("kd"))
        return self.factory(PlantScales.from_config(vehicle, config), **kwargs)


def _paper_pid(scales: PlantScales, kp=None, ki=None, kd=None):
    if kp is None:
        raise ParameterError("kp is required for --controller paper-pid (ki and kd default to 0)")
    return PaperPID(scales, kp, ki or 0.0, kd or 0.0)


def _lqr(scales: PlantScales):
    from .lqr import LQGController  # scipy's Riccati solvers load only when an LQR is built

    return LQGController.from_scales(scales)


def _mpc(scales: PlantScales):
    from .mpc import MPCController  # osqp loads only when an MPC is built

    return MPCController.from_scales(scales)


def _ltv_lqg(scales: PlantScales, config):
    from .ltv_lqg import LTVLQGController  # the time-varying model loads only when it is built

    return LTVLQGController(scales, config)


def _oracle(scales: PlantScales):
    from .oracle import OracleController  # the time-varying model loads only when the ceiling is computed

    return OracleController()


#: the registry, in the order the benchmark and the help list them (the privileged ceiling last)
RECORDS: tuple[ControllerRecord, ...] = (
    ControllerRecord("paper-pid", _paper_pid, SENSOR_ONLY, "the paper's PID on hand-set gains (--kp, --ki, --kd)",
                     needs=("gains",)),
    ControllerRecord("zn-pid", ZNPID, SENSOR_ONLY, "the paper's PID, Ziegler-Nichols gains per speed",
                     residual_base=True, in_benchmark=True, prepare=prime_zn_cache),
    ControllerRecord("gap-pid", GapPID, SENSOR_ONLY, "the stabilising gap cascade (the score's reference)",
                     residual_base=True, in_benchmark=True, anchor=True),
    ControllerRecord("lqr", _lqr, SENSOR_ONLY, "the LQG anchor", residual_base=True, in_benchmark=True, anchor=True),
    ControllerRecord("mpc", _mpc, SENSOR_ONLY, "constrained MPC on the LQG design (OSQP)", residual_base=True,
                     in_benchmark=True, anchor=True),
    # causal (the observation only) but designed on the guideway's model and the rail's statistics; its per-episode
    # estimator is not carried by the residual wrapper: no residual base
    ControllerRecord("ltv-lqg", _ltv_lqg, MODEL_BASED_CAUSAL, "the causal time-varying LQG on the design model",
                     needs=("config",), in_benchmark=True),
    ControllerRecord("oracle", _oracle, PRIVILEGED_KIND, "privileged, clairvoyant ceiling", in_benchmark=True),
)
REGISTRY: dict[str, ControllerRecord] = {r.name: r for r in RECORDS}
#: controllers that read only the env's sensor observation (sensor-only and model-based causal)
CLASSIC = tuple(r.name for r in RECORDS if not r.privileged)
#: privileged controllers: they read the env's full state and know the episode in advance (``bind_env``)
PRIVILEGED = tuple(r.name for r in RECORDS if r.privileged)
CONTROLLERS = CLASSIC + PRIVILEGED
#: the controllers a residual policy may add to (``residual_base``)
RESIDUAL_BASES = tuple(r.name for r in RECORDS if r.residual_base)
#: the controllers that take hand-set gains
GAIN_CONTROLLERS = tuple(r.name for r in RECORDS if "gains" in r.needs)
#: what ``maglev benchmark`` runs: the causal controllers, then the privileged ceiling (its row last)
BENCHMARK_CONTROLLERS = (tuple(r.name for r in RECORDS if r.in_benchmark and not r.privileged)
                         + tuple(r.name for r in RECORDS if r.in_benchmark and r.privileged))
#: the baselines of the benchmark's probability of improvement
ANCHOR_CONTROLLERS = tuple(r.name for r in RECORDS if r.anchor)
#: the benchmark's ceiling: its one privileged controller
CEILING_CONTROLLER = next(r.name for r in RECORDS if r.in_benchmark and r.privileged)


def controller_record(name: str) -> ControllerRecord:
    """The record of ``name``; ParameterError naming the controllers."""
    if name not in REGISTRY:
        raise ParameterError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")
    return REGISTRY[name]


def controller_help() -> str:
    """The controllers as the command line's ``--controller`` help lists them (privileged ones with their summary)."""
    return ", ".join(n if not REGISTRY[n].privileged else f"{n} ({REGISTRY[n].summary})" for n in CONTROLLERS)


def make_classic(name: str, vehicle: VehicleParams, config, kp=None, ki=None, kd=None) -> Controller:
    """The registered controller ``name`` for ``vehicle`` on the env ``config`` (``kp``/``ki``/``kd``: for a
    controller that takes gains)."""
    return controller_record(name).build(vehicle, config, {"kp": kp, "ki": ki, "kd": kd})
