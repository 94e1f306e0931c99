"""maglev_env: a Gymnasium environment for the levitation control of a maglev vehicle crossing a flexible
two-span guideway, on the incremental-iterative Newmark solver of the source paper.

``import maglev_env`` registers ``MaglevTwoSpan-v0`` (with a native vector env for ``gym.make_vec``).
"""
from gymnasium.envs.registration import register, registry

from .params import GuidewayParams, ParameterError, SolverParams, VehicleParams, load_guideway, load_solver, load_vehicle

__version__ = "0.1.0"

ENV_ID = "MaglevTwoSpan-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="maglev_env.env:MaglevTwoSpanEnv",
        vector_entry_point="maglev_env.vector_env:MaglevTwoSpanVectorEnv",
    )


def __getattr__(name):  # the env classes import gymnasium spaces and the kernel: load them on first use
    if name == "MaglevTwoSpanEnv":
        from .env import MaglevTwoSpanEnv

        return MaglevTwoSpanEnv
    if name == "MaglevTwoSpanVectorEnv":
        from .vector_env import MaglevTwoSpanVectorEnv

        return MaglevTwoSpanVectorEnv
    raise AttributeError(name)


__all__ = ["ENV_ID", "GuidewayParams", "VehicleParams", "SolverParams", "ParameterError", "load_guideway",
           "load_vehicle", "load_solver", "MaglevTwoSpanEnv", "MaglevTwoSpanVectorEnv"]
