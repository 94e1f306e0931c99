"""maglev_env: a Gymnasium environment for the levitation control of a maglev vehicle crossing a flexible
two-span guideway, on the incremental-iterative Newmark solver of the source paper.

``import maglev_env`` registers the env id of every task of ``maglev_env.tasks.TASKS``: ``MaglevTwoSpan-v0`` (the paper's smooth guideway, instantaneous sensors) and
``MaglevTwoSpanRough-v0`` (the same set-up on a rough guideway: the "medium" irregularity class of
``configs/irregularity.yaml`` and a 1 ms sensor delay; docs/model.md §1) and ``MaglevTwoSpanRough-v1``
(that rail under a 3.1 m distributed magnet with averaging gap sensors and a supply sized by the force
slew rate, ``configs/rough_v1.yaml``), each with a native vector env for ``gym.make_vec``.
"""
from .params import (
    GuidewayParams,
    ParameterError,
    SolverParams,
    VehicleParams,
    load_guideway,
    load_solver,
    load_vehicle,
)
from .tasks import TASKS, Task, get_task, register_envs

__version__ = "0.1.0"

#: the tasks' env ids and settings (the records of ``maglev_env.tasks.TASKS``, named as before)
ENV_ID = TASKS["smooth"].env_id
ROUGH_ENV_ID = TASKS["rough-v0"].env_id
ROUGH_KWARGS = dict(TASKS["rough-v0"].settings)
ROUGH_V1_ENV_ID = TASKS["rough"].env_id
#: the v1 rough task's settings (configs/rough_v1.yaml)
ROUGH_V1_KWARGS = dict(TASKS["rough"].settings)

register_envs()


def __getattr__(name):  # the env classes import gymnasium spaces and the kernel: load them on first use
    if name == "MaglevTwoSpanEnv":
        from .env import MaglevTwoSpanEnv

        return MaglevTwoSpanEnv
    if name == "MaglevTwoSpanVectorEnv":
        from .vector_env import MaglevTwoSpanVectorEnv

        return MaglevTwoSpanVectorEnv
    raise AttributeError(name)


__all__ = ["TASKS", "Task", "get_task", "ENV_ID", "ROUGH_ENV_ID", "ROUGH_KWARGS", "ROUGH_V1_ENV_ID", "ROUGH_V1_KWARGS", "GuidewayParams", "VehicleParams", "SolverParams", "ParameterError", "load_guideway",
           "load_vehicle", "load_solver", "MaglevTwoSpanEnv", "MaglevTwoSpanVectorEnv"]
