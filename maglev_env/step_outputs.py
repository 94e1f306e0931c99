"""Reusable sets of the vector env's step outputs: new arrays for every step, without allocating them.

The vector env hands out the kernel's output arrays of a step (observation, reward, the flag rows that are
terminated and truncated, the info rows) as its results, without a copy; a later step must therefore never
write into arrays that anyone still holds. Allocating them anew each step, with the ~25 row views of the
info dict, was about a sixth of a step at 64 sub-envs (docs/performance_env.md). A ``StepOutputs`` is one
such set, all of it views of one buffer, with its info dict's views made once; ``OutputPool.take`` returns
a set nobody outside the pool references any more, which CPython's reference counts tell exactly:

* every array handed out is one of the set's views, or a view a caller made of one (whose ``base`` is then
  the set's buffer: NumPy points a view of a view at the array that owns the memory);
* so the set is free when the buffer's count and each view's count are what the set itself holds.

A set still held (a caller keeping the last observation while it computes the next action, a replay buffer
keeping a reference) is skipped; when every set is held, a new one is made (up to ``MAX_SETS``, then sets
that are not pooled). The arrays thus behave as fresh ones: no step changes what an earlier one returned.
"""
from __future__ import annotations

import sys

import numpy as np

from . import kernel as K

#: pooled sets at most per vector env, and their bytes at most (a caller holding more steps' results gets unpooled
#: sets, freed as before when dropped; at a million sub-envs one set is ~250 MB)
MAX_SETS = 8
MAX_POOL_BYTES = 64 * 2 ** 20


def _carve(buffer: np.ndarray, offset: int, shape: tuple, dtype) -> tuple[np.ndarray, int]:
    """A C-contiguous view of ``buffer`` (uint8) at ``offset``, 64-byte aligned, and the offset after it."""
    offset = (offset + 63) // 64 * 64
    size = int(np.prod(shape)) * np.dtype(dtype).itemsize
    return buffer[offset:offset + size].view(dtype).reshape(shape), offset + size


class StepOutputs:
    """One step's outputs: ``task`` (the kernel's ``Task`` with the persistent arrays of ``template`` and this
    set's reward, info, flags, obs32 and iters) and ``infos`` (the info dict's entries: the rows, the int64
    iterations, the flag rows and the all-True masks)."""

    def __init__(self, template: K.Task, num: int, info_stride: int, info_keys: tuple, flag_keys: tuple,
                 mask_keys: list[str]):
        obs_dim = template.obs32.shape[1]
        parts = [((num,), np.float64), ((K.N_INFO, info_stride), np.float64), ((K.N_FLAGS, num), np.bool_),
                 ((num, obs_dim), np.float32), ((num,), np.int64), ((num,), np.bool_)]
        total = sum(int(np.prod(s)) * np.dtype(d).itemsize + 64 for s, d in parts) + 64
        self.buffer = np.empty(total, dtype=np.uint8)
        arrays, offset = [], 0
        for shape, dtype in parts:
            array, offset = _carve(self.buffer, offset, shape, dtype)
            arrays.append(array)
        reward, info, flags, obs32, self.iterations, self.all_true = arrays
        self.task = K.Task(template.ed, template.obs, reward, info, flags, template.delay, obs32, self.iterations)
        self.infos = dict(zip(info_keys, info[:, :num]))
        self.infos["solver_iterations"] = self.iterations
        self.infos.update(zip(flag_keys, flags[K.F_CROSSED:]))
        self.infos.update(dict.fromkeys(mask_keys, self.all_true))
        self.terminated, self.truncated = flags[K.F_TERMINATED], flags[K.F_TRUNCATED]
        # the objects whose reference counts tell whether anyone outside holds this set
        # (each once: the masks are one array)
        self._watched = tuple({id(o): o for o in (self.buffer, *arrays, *self.infos.values(), self.terminated,
                                                  self.truncated)}.values())
        self._held_by_set = -1  # set by ``settle`` once this constructor's local names are gone

    def settle(self) -> StepOutputs:
        """Record the reference counts the set holds by itself (call right after construction, before the
        set is used)."""
        self._held_by_set = self._count()
        return self

    def _count(self) -> int:
        return sum(map(sys.getrefcount, self._watched))

    def free(self) -> bool:
        """True when nothing outside this set references its arrays (nor a view of them)."""
        return self._count() == self._held_by_set

    def fill_infos(self) -> dict[str, np.ndarray]:
        """A new info dict of this set's arrays after the kernel call (the masks set again: a caller may have
        written into them before letting them go)."""
        self.all_true.fill(True)
        return self.infos.copy()


class OutputPool:
    """The pooled ``StepOutputs`` of one vector env's ``core`` (``MaglevCore``), taken oldest first (the newest is
    the likeliest held). The sets share the core's persistent arrays (ed, obs, delay); where the core's have been
    replaced (``MaglevCore.restore_state`` makes a new obs), the pool starts again from them."""

    def __init__(self, core, info_keys: tuple, flag_keys: tuple, mask_keys: list[str]):
        self._core = core
        self._keys = (info_keys, flag_keys, mask_keys)
        self._start()

    def _start(self) -> None:
        self._template = self._core.task
        self._sets: list[StepOutputs] = []
        self._next = 0

    def take(self) -> StepOutputs:
        """A set nobody holds: a pooled one if one is free, else a new one (pooled while under MAX_SETS)."""
        t, now = self._template, self._core.task
        if now.obs is not t.obs or now.ed is not t.ed or now.delay is not t.delay:
            self._start()
        count = len(self._sets)
        for k in range(count):
            index = (self._next + k) % count
            outputs = self._sets[index]
            if outputs.free():
                self._next = (index + 1) % count
                return outputs
        outputs = StepOutputs(self._template, self._core.num, self._core._info_stride, *self._keys).settle()
        if count < MAX_SETS and (count + 1) * outputs.buffer.nbytes <= MAX_POOL_BYTES:
            self._sets.append(outputs)
            self._next = 0
        return outputs
