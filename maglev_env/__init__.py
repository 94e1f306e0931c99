"""maglev_env: a Gymnasium environment for the levitation control of a maglev vehicle crossing a flexible
two-span guideway, on the incremental-iterative Newmark solver of the source paper.

``import maglev_env`` registers ``MaglevTwoSpan-v0`` (the paper's smooth guideway, instantaneous sensors) and
``MaglevTwoSpanRough-v0`` (the same set-up on a rough guideway: the "medium" irregularity class of
``configs/irregularity.yaml`` and a 1 ms sensor delay; docs/model.md §1) and ``MaglevTwoSpanRough-v1``
(that rail under a 3.1 m distributed magnet with averaging gap sensors and a supply sized by the force
slew rate, ``configs/rough_v1.yaml``), each with a native vector env for ``gym.make_vec``.
"""
from gymnasium.envs.registration import register, registry

from .params import (
    GuidewayParams,
    ParameterError,
    SolverParams,
    VehicleParams,
    load_guideway,
    load_solver,
    load_vehicle,
)

__version__ = "0.1.0"

ENV_ID = "MaglevTwoSpan-v0"
ROUGH_ENV_ID = "MaglevTwoSpanRough-v0"
#: the rough task's settings: a seeded "medium" profile per episode (2.3 mm rms railway spectrum plus a
#: span-periodic camber) and one control period (1 ms at the default 1 kHz) of sensor delay, the order
#: of an EMS gap sensor's filter plus the controller's computation (docs/model.md §1)
ROUGH_KWARGS = {"irregularity": "medium", "sensor_delay_steps": 1}
ROUGH_V1_ENV_ID = "MaglevTwoSpanRough-v1"


def _rough_v1_kwargs() -> dict:
    """The settings of MaglevTwoSpanRough-v1 from configs/rough_v1.yaml (the distributed magnet, the supply
    as a force slew rate, the rail and the sensor delay; docs/model.md §1)."""
    from .params import CONFIG_DIR
    from .yaml_safe import safe_load

    with open(CONFIG_DIR / "rough_v1.yaml", encoding="utf-8") as handle:
        data = safe_load(handle)
    data["gap_sensor_positions"] = tuple(float(p) for p in data["gap_sensor_positions"])
    return data


#: the v1 rough task's settings (configs/rough_v1.yaml)
ROUGH_V1_KWARGS = _rough_v1_kwargs()

for _id, _kwargs in ((ENV_ID, {}), (ROUGH_ENV_ID, ROUGH_KWARGS), (ROUGH_V1_ENV_ID, ROUGH_V1_KWARGS)):
    if _id not in registry:
        register(
            id=_id,
            entry_point="maglev_env.env:MaglevTwoSpanEnv",
            vector_entry_point="maglev_env.vector_env:MaglevTwoSpanVectorEnv",
            kwargs=dict(_kwargs),
        )


def __getattr__(name):  # the env classes import gymnasium spaces and the kernel: load them on first use
    if name == "MaglevTwoSpanEnv":
        from .env import MaglevTwoSpanEnv

        return MaglevTwoSpanEnv
    if name == "MaglevTwoSpanVectorEnv":
        from .vector_env import MaglevTwoSpanVectorEnv

        return MaglevTwoSpanVectorEnv
    raise AttributeError(name)


__all__ = ["ENV_ID", "ROUGH_ENV_ID", "ROUGH_KWARGS", "ROUGH_V1_ENV_ID", "ROUGH_V1_KWARGS", "GuidewayParams", "VehicleParams", "SolverParams", "ParameterError", "load_guideway",
           "load_vehicle", "load_solver", "MaglevTwoSpanEnv", "MaglevTwoSpanVectorEnv"]
