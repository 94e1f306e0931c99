"""An episode's reset seed and plant, as ``agents`` has always imported them: a re-export of
``maglev_env.tasks``, where an episode's identity (task, plant seed, vehicle, speed) is mapped to its env
settings and reset seed once (``episode_setup``, ``episode_seed``, ``plant_kwargs``; docs/model.md §7)."""
from __future__ import annotations

from maglev_env.tasks import (  # noqa: F401  (the names agents and its scripts import from here)
    RANDOMIZATION,
    SEED_BITS,
    EpisodeSetup,
    env_settings,
    episode_identity,
    episode_seed,
    episode_setup,
    plant_kwargs,
    schedule_seeds,
)
