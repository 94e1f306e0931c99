"""Rail hygiene: training draws its rails from a realization that evaluation and the benchmark never use.

The env's ``rail_bank`` (``maglev_env.irregularity.RAIL_BANKS``) selects the realization of the rail class an
episode's profile is a window of: "test" (the default: every evaluation's, the benchmark's, today's rails) or
"train" (an independent realization of the same class). ``maglev train`` (its training envs and its model
selection), ``maglev distill`` (rollouts, labels, model selection and its reference J), ``maglev sweep`` (the
trials' objective) and ``agents.training.dagger_ltv`` run on "train"; ``maglev evaluate`` and ``maglev benchmark``
on "test" (a model's JSON never carries the bank into an evaluation: ``agents.policies.bundle.policy_env_kwargs``
drops it). On the smooth guideway the setting changes nothing (no rail is drawn). docs/learning.md.
"""
from __future__ import annotations

from maglev_env.params import ParameterError

TRAIN_BANK = "train"
TEST_BANK = "test"


def training_env_kwargs(env_kwargs: dict | None, source: str = "env_kwargs") -> dict:
    """``env_kwargs`` on the training rails (``rail_bank="train"``); a setting that names the test bank (or
    anything else) is refused: ParameterError naming ``source``'s rail_bank and the one value training accepts."""
    kwargs = dict(env_kwargs or {})
    bank = kwargs.get("rail_bank", TRAIN_BANK)
    if bank != TRAIN_BANK:
        raise ParameterError(f"{source}: rail_bank must be {TRAIN_BANK!r} for training (the {TEST_BANK!r} bank is "
                             f"evaluation's and the benchmark's only), got {bank!r:.60}")
    kwargs["rail_bank"] = TRAIN_BANK
    return kwargs
