"""A policy's memory: the observation it acts on built from the env's observation history ("history" features).

A plain policy with memory keeps no hidden state of its own: at every control period its network reads

    [the current observation (all channels),
     the last ``frames - 1`` observations of the memory ``channels`` before it (frame stacking),
     exponential traces e_tau of those channels, e_tau <- e_tau + (x - e_tau) / tau, one per time constant ``tau``
     in ``traces`` (control periods), started at the episode's first value]

with ``channels`` the sensor channels 0-4 and the last applied action (channel 7) by default: a fixed linear
filter bank of the sensor and action history (the traces reach back ~tau periods each) and an MLP readout. The
history restarts at every episode start (SB3's ``episode_start``; where a caller gives none, a new episode is told
by its position channel going back). ``HistorySpec`` is written to the model's JSON as ``memory`` (``to_dict``)
and read back by ``load_policy``, which then builds the same features before the network (``HistoryFeatures``);
``HistoryObservation`` is the same as a Gymnasium wrapper (an SB3 model on it has the features' observation
space). One definition serves training and evaluation, so they cannot disagree.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_env.observation import OBS_LAST_ACTION, OBS_LIMIT, OBS_POSITION

from ..common.errors import ModelLoadError

DEFAULT_CHANNELS = (0, 1, 2, 3, 4, OBS_LAST_ACTION)


@dataclass(frozen=True)
class HistorySpec:
    """What the memory keeps (module docstring): ``frames`` >= 1 (1: none stacked), ``traces`` time constants in
    control periods (each >= 1), ``channels`` the observation channels both are built of."""

    frames: int = 4
    traces: tuple = (2.0, 8.0, 32.0, 128.0, 512.0)
    channels: tuple = DEFAULT_CHANNELS

    kind = "history"

    def __post_init__(self) -> None:
        if isinstance(self.frames, bool) or not isinstance(self.frames, int) or not 1 <= self.frames <= 1000:
            raise ValueError(f"memory.frames must be an integer in 1..1000, got {self.frames!r}")
        traces = tuple(float(t) for t in self.traces)
        if not all(math.isfinite(t) and 1.0 <= t <= 1e6 for t in traces):
            raise ValueError(f"memory.traces must be time constants in [1, 1e6] control periods, got {self.traces!r}")
        channels = tuple(int(c) for c in self.channels)
        if not channels or len(set(channels)) != len(channels) or min(channels) < 0:
            raise ValueError(f"memory.channels must be distinct observation channel indices, got {self.channels!r}")
        object.__setattr__(self, "traces", traces)
        object.__setattr__(self, "channels", channels)

    def dim(self, obs_dim: int) -> int:
        """The features' length for an observation of ``obs_dim`` channels."""
        if max(self.channels) >= obs_dim:
            raise ValueError(f"memory.channels {self.channels} do not fit an observation of {obs_dim} channels")
        return obs_dim + len(self.channels) * (self.frames - 1 + len(self.traces))

    def describe(self) -> str:
        return (f"history features: the current observation, the last {self.frames - 1} observations of channels "
                f"{list(self.channels)} (frame stacking) and exponential traces of them with time constants "
                f"{[int(t) if t.is_integer() else t for t in self.traces]} control periods")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "frames": self.frames, "traces": list(self.traces), "channels": list(self.channels),
                "description": self.describe()}

    @classmethod
    def from_dict(cls, data) -> HistorySpec | None:
        """The spec of a model JSON's ``memory`` (None: no memory); ValueError naming what is wrong."""
        if data is None:
            return None
        if not isinstance(data, dict) or data.get("kind") != cls.kind:
            raise ValueError(f"memory must be a mapping with kind {cls.kind!r}, got {data!r:.80}")
        unknown = set(data) - {"kind", "frames", "traces", "channels", "description"}
        if unknown:
            raise ValueError(f"memory: unknown key(s) {sorted(unknown)}")
        return cls(frames=data.get("frames", 4), traces=tuple(data.get("traces", ())),
                   channels=tuple(data.get("channels", DEFAULT_CHANNELS)))

    def observation_space(self, base):
        """The features' Box for an env observation space ``base`` (bounded as the channels are, traces too)."""
        from gymnasium import spaces

        return spaces.Box(-OBS_LIMIT, OBS_LIMIT, (self.dim(int(base.shape[0])),), np.float32)


class HistoryFeatures:
    """The features of ``spec`` for a batch of sub-envs, one history per row (reset at episode starts)."""

    def __init__(self, spec: HistorySpec):
        self.spec = spec
        self.frames: np.ndarray | None = None   # (n, frames - 1, channels), newest first
        self.traces: np.ndarray | None = None   # (n, traces, channels)
        self.position: np.ndarray | None = None
        self.alpha = 1.0 / np.asarray(spec.traces, dtype=np.float64)[None, :, None]
        self.cols = np.asarray(spec.channels)

    def reset(self) -> None:
        self.frames = self.traces = self.position = None

    def __call__(self, obs, episode_start=None) -> np.ndarray:
        """(n, dim) features of the observations ``obs`` (n, obs_dim) given this step's ``episode_start``."""
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        obs = obs.reshape(1, -1) if single else obs
        n, spec = obs.shape[0], self.spec
        x = obs[:, self.cols]
        if self.frames is None or self.frames.shape[0] != n:
            self.frames = np.zeros((n, spec.frames - 1, x.shape[1]))
            self.traces = np.zeros((n, len(spec.traces), x.shape[1]))
            starts = np.ones(n, dtype=bool)
        elif episode_start is not None:
            starts = np.asarray(episode_start, dtype=bool).reshape(n)
        else:  # no episode_start given: a new episode is one whose position went back
            starts = obs[:, OBS_POSITION] < self.position - 1e-9
        if starts.any():
            self.frames[starts] = x[starts, None, :]
            self.traces[starts] = x[starts, None, :]
        self.traces += self.alpha * (x[:, None, :] - self.traces)
        out = np.concatenate([obs, self.frames.reshape(n, -1), self.traces.reshape(n, -1)], axis=1)
        if spec.frames > 1:
            self.frames[:, 1:] = self.frames[:, :-1]
            self.frames[:, 0] = x
        self.position = obs[:, OBS_POSITION].copy()
        out = np.clip(out, -OBS_LIMIT, OBS_LIMIT)
        return out[0] if single else out


def memory_of(meta: dict, source) -> HistorySpec | None:
    """The memory a model's metadata names (None: a memoryless policy); ModelLoadError naming ``source``."""
    try:
        return HistorySpec.from_dict(meta.get("memory"))
    except (TypeError, ValueError) as exc:
        raise ModelLoadError(f"controller: {source}: {exc}") from None


def history_wrapper(env, spec: HistorySpec):
    """``env`` (a Gymnasium env) whose observation is ``spec``'s features (``HistoryObservation``)."""
    import gymnasium as gym

    class HistoryObservation(gym.ObservationWrapper):
        """The env with ``spec``'s history features as its observation (reset at every ``reset``)."""

        def __init__(self, inner):
            super().__init__(inner)
            self.memory = HistoryFeatures(spec)
            self.observation_space = spec.observation_space(inner.observation_space)
            self._start = True

        def reset(self, **kwargs):
            self._start = True
            return super().reset(**kwargs)

        def observation(self, observation):
            out = self.memory(observation, np.array([self._start]))
            self._start = False
            return out.astype(np.float32)

    return HistoryObservation(env)
