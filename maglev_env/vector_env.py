"""MaglevTwoSpanVectorEnv: N maglev crossings advanced by one batched solver call per step.

The ``vector_entry_point`` of MaglevTwoSpan-v0 (``gym.make_vec("MaglevTwoSpan-v0", num_envs=N)``).
Sub-env i draws from its own generator, seeded ``seed + i`` as Gymnasium's SyncVectorEnv does, so that
sub-env i behaves exactly as ``MaglevTwoSpanEnv`` reset with ``seed + i``.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import kernel as K
from .core import MaglevCore, make_config
from .env import MaglevTwoSpanEnv, checked_action
from .observation import OBS_LIMIT
from .params import ParameterError, check_range, check_seed, short_repr
from .step_outputs import StepOutputs

_F64, _F32 = np.dtype(np.float64), np.dtype(np.float32)  # NumPy's built-in dtypes are singletons (else: the long path)


class MaglevTwoSpanVectorEnv(VectorEnv):
    """Batched MaglevTwoSpan-v0 (see ``MaglevTwoSpanEnv`` for spaces, reward and episode end).

    ``autoreset_mode``: ``AutoresetMode.NEXT_STEP`` (Gymnasium's default: the step after an episode ends
    returns the reset observation with reward 0) or ``AutoresetMode.SAME_STEP`` (the reset observation is
    returned in the same step, the last one in ``infos["final_obs"]``, used by the SB3 adapter).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1000, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **kwargs: Any):
        self.num_envs = check_range("num_envs", num_envs, 0, 1_000_000, integer=True)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        mode = AutoresetMode(autoreset_mode) if not isinstance(autoreset_mode, AutoresetMode) else autoreset_mode
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        self.render_mode = render_mode
        self.config = make_config(kwargs)
        # one frame per control period is simulated time (MaglevTwoSpanEnv.metadata)
        self.metadata = {**self.metadata, "autoreset_mode": mode,
                         "render_fps": 1.0 / (self.config.dt_s * self.config.control_substeps)}
        self.core = MaglevCore(self.num_envs, self.config)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.single_observation_space = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.core.obs_dim,), np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        self.prev_done = np.zeros(self.num_envs, dtype=bool)
        self._outputs = self.core.output_pool()
        self._noisy = self.config.sensor_noise > 0.0  # (the config is frozen)
        self._started = False
        self._renderer = None

    # pickling (and copy.deepcopy): the compiled kernel's entry points cannot be pickled, so the core is
    # rebuilt from the config and its state containers restored (``MaglevCore.copy_state``)
    def __getstate__(self):
        state = {k: v for k, v in self.__dict__.items() if k not in ("core", "_renderer", "_outputs")}
        state["core_state"] = self.core.copy_state()
        return state

    def __setstate__(self, state):
        state = dict(state)
        core_state = state.pop("core_state")
        self.__dict__.update(state)
        self.core = MaglevCore(self.num_envs, self.config)
        self.core.restore_state(core_state)
        self._outputs = self.core.output_pool()
        self._renderer = None

    # ---- helpers ----------------------------------------------------------------------------------
    def _noise(self, idx: Sequence[int] | None = None) -> np.ndarray | None:
        sigma = self.config.sensor_noise
        if sigma <= 0.0:
            return None
        noise = np.zeros((self.num_envs, 5))
        for i in (range(self.num_envs) if idx is None else idx):
            noise[i] = self.rngs[i].normal(0.0, sigma, size=(1, 5))[0]
        return noise

    def _options_for(self, i: int, options: dict | None) -> dict | None:
        """Reset options for sub-env i: a list/array value of length num_envs gives one entry per sub-env."""
        if options is None:
            return None
        if not isinstance(options, Mapping):
            raise ParameterError(f"options must be a dict of reset options or None, got {short_repr(options)}")
        out = {}
        for key, value in options.items():
            if isinstance(value, np.ndarray) and value.ndim == 0:
                out[key] = value.item()  # a 0-d array is one value
            elif isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, str):
                if np.ndim(value) == 0 or len(value) != self.num_envs:
                    raise ParameterError(f"reset option {key!r} must be one value or {self.num_envs} values, "
                                         f"got {np.shape(value)}")
                out[key] = value[i]
            else:
                out[key] = value
        return out

    def _checked_seeds(self, seed) -> list | None:
        """Per-sub-env seeds of ``reset(seed=...)``: None, an int (sub-env i gets seed + i) or num_envs seeds."""
        if seed is None:
            return None
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            base = check_seed("seed", seed)
            return [base + i for i in range(self.num_envs)]
        if not isinstance(seed, (list, tuple, np.ndarray)) or np.ndim(seed) != 1:
            raise ParameterError(f"seed must be None, an integer >= 0 or a list of {self.num_envs} of them, "
                                 f"got {short_repr(seed)}")
        if len(seed) != self.num_envs:
            raise ParameterError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seed)}")
        return [check_seed(f"seed[{i}]", s) for i, s in enumerate(seed)]

    def _call(self, mode: np.ndarray, actions: np.ndarray, noise: np.ndarray | None) -> StepOutputs:
        """One kernel call writing into a set of output arrays nobody holds (``step_outputs``): the step's
        observation, reward, flags and info arrays, handed out as its results without a copy."""
        outputs = self._outputs.take()
        self.core.call(mode, actions, noise, outputs=outputs.task)
        return outputs

    def _checked_actions(self, actions) -> np.ndarray:
        """``actions`` as (num_envs,) float64 values, or the error naming what is wrong; a float64 or float32
        array of shape (num_envs, 1) or (num_envs,) (what a policy returns) takes the short path. That they are
        finite is checked by the kernel before it runs anything (``MaglevCore.call``), or here where the step
        draws sensor noise first (a refused step must leave the generators as they were)."""
        num = self.num_envs
        if not (type(actions) is np.ndarray and (actions.dtype is _F64 or actions.dtype is _F32)
                and (actions.shape == (num, 1) or actions.shape == (num,))):
            actions = checked_action("actions", actions)
            if actions.size != num or (actions.ndim == 2 and actions.shape[1] != 1) or actions.ndim > 2:
                raise ValueError(f"actions must have shape ({num}, 1), got {np.shape(actions)}")
        actions = actions.reshape(num).astype(np.float64, copy=False)
        if self._noisy and np.count_nonzero(np.isfinite(actions)) != num:
            raise ValueError("actions must be finite, got NaN or inf")
        return actions

    # ---- API --------------------------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        # validate every sub-env's seed and options first, then change: a refused reset leaves every
        # sub-env (and its generator) as it was
        seeds = self._checked_seeds(seed)
        per_env = [self._options_for(i, options) for i in range(self.num_envs)]
        per_env = [None if o is None else self.core._checked_options(o) for o in per_env]
        if seeds is not None:
            self.rngs = [seeding.np_random(s)[0] for s in seeds]
        for i in range(self.num_envs):
            self.core.reset_one(i, self.rngs[i], per_env[i])
        outputs = self._call(self.core._observe_all, self.core._no_action, self._noise())
        self.prev_done = np.zeros(self.num_envs, dtype=bool)
        self._started = True
        return outputs.task.obs32, outputs.fill_infos()

    def step(self, actions):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        actions = self._checked_actions(actions)
        core = self.core
        # one kernel call for every sub-env into output arrays nobody holds (``_call``), handed out as this
        # step's results without a copy: observation, reward, terminated, truncated and the info arrays
        if self.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP:
            # sub-envs whose episode ended on the previous step restart now (observed only), with reward 0
            restart = np.flatnonzero(self.prev_done) if np.count_nonzero(self.prev_done) else None
            if restart is None:
                mode = core._step_all
            else:
                if np.count_nonzero(np.isfinite(actions)) != self.num_envs:  # before the restarts change anything
                    raise ValueError("actions must be finite, got NaN or inf")
                for i in restart.tolist():
                    core.reset_one(i, self.rngs[i])
                mode = (~self.prev_done).astype(np.int8)
            outputs = self._outputs.take()
            core.call(mode, actions, self._noise() if self._noisy else None, outputs.task)
            task = outputs.task
            reward, flags = task.reward, task.flags
            terminated, truncated = outputs.terminated, outputs.truncated
            if restart is not None:
                reward[restart] = 0.0
                flags[:K.F_DIVERGED + 1, restart] = False  # a restarted sub-env has not ended (nor crossed, failed...)
            self.prev_done = terminated | truncated
            return task.obs32, reward, terminated, truncated, outputs.fill_infos()
        # SAME_STEP: the final observation and info are kept, the sub-env resets at once
        outputs = self._outputs.take()
        core.call(core._step_all, actions, self._noise() if self._noisy else None, outputs.task)
        task = outputs.task
        obs, reward = task.obs32, task.reward
        terminated, truncated = outputs.terminated, outputs.truncated
        infos = outputs.fill_infos()
        done_mask = terminated | truncated
        if np.count_nonzero(done_mask):
            done = np.flatnonzero(done_mask)
            # the observe-only call below rewrites the reset sub-envs' entries of this step's arrays in place:
            # the observation and the info arrays (rows of them) then hold the reset ones, as SyncVectorEnv's;
            # the step's own results are kept here
            reward, terminated, truncated = reward.copy(), terminated.copy(), truncated.copy()
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in done:
                final_obs[i] = obs[i].copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, done_mask
            infos["final_info"] = {k: v.copy() for k, v in infos.items() if not k.startswith(("final", "_final"))}
            infos["_final_info"] = done_mask
            for i in done.tolist():
                core.reset_one(i, self.rngs[i])
            mode = np.full(self.num_envs, -1, dtype=np.int8)  # the others are left as they are
            mode[done] = 0
            core.call(mode, core._no_action, self._noise(done))  # observe the reset states, in place
        return obs, reward, terminated, truncated, infos

    def full_state(self) -> dict:
        """Privileged: copies of every sub-env's full physical state (``maglev_env.privileged.full_state``)."""
        from .privileged import full_state

        return full_state(self)

    def plant_description(self, i: int) -> dict:
        """Privileged: sub-env i's episode plant and rail profile (``maglev_env.privileged.plant_description``)."""
        from .privileged import plant_description

        return plant_description(self, i)

    render = MaglevTwoSpanEnv.render  # the same frame, of sub-env 0

    def close_extras(self, **kwargs):
        self._renderer = None
