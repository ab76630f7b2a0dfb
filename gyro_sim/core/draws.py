"""Seeded standard normals drawn block by block: the same bits as one whole sequence, whatever the blocks."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def generator(seed: int, child: int) -> np.random.Generator:
    """The generator of child stream ``child`` of ``seed``.

    1 the thermal noise, 2 the drift, 3 the pick-off, 4 the drive voltage; the disturbance draws from
    ``seed`` itself (``np.random.default_rng``).
    """
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(child,))))


class NormalStream:
    """The standard normals of child stream ``child`` of ``seed`` (``generator``), in consecutive blocks of periods.

    Args:
        seed: The run's seed (``disturbance.seed``).
        child: Which source's stream (``generator``).
    """

    def __init__(self, seed: int, child: int) -> None:
        self._rng = generator(seed, child)
        self._next = 0

    def block_into(self, start: int, stop: int, out: NDArray[np.float64]) -> None:
        """Write the draws of periods start … stop − 1 into ``out`` ((stop − start, ·), C-contiguous)."""
        if start != self._next:
            raise ValueError(f"block {start}…{stop} is not the next block (from {self._next}) of the stream")
        self._rng.standard_normal(out=out)
        self._next = stop
