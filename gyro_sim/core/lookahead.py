"""A per-period signal read one period at a time, filled a block ahead: what a node needs, in O(block)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Fill = Callable[[int, int, NDArray[np.float64]], None]
"""fill(start, stop, out): write the signal of periods start … stop − 1 into out."""


class Lookahead:
    """Rows of a signal, ``BLOCK`` periods at a time from ``fill``: the same bits as one whole sequence.

    The streams behind it draw in consecutive blocks, so k must not go back before the current block.

    Args:
        fill: Writes the rows of a block of periods.
        width: Values per period (0: one scalar).
    """

    BLOCK = 4096

    def __init__(self, fill: Fill, width: int = 0) -> None:
        self._fill, self._width = fill, width
        self._start = 0
        self._rows = np.empty((0, width) if width else 0)

    def _row(self, k: int) -> NDArray[np.float64]:
        """The row of period k (a 0-d view for a scalar signal)."""
        i = k - self._start
        if not 0 <= i < len(self._rows):
            self._start, i = k, 0
            self._rows = np.empty((self.BLOCK, self._width) if self._width else self.BLOCK)
            self._fill(k, k + self.BLOCK, self._rows)
        row: NDArray[np.float64] = self._rows[i]
        return row


class StreamRows(Lookahead):
    """The rows of a stream of draws (``width`` values a period), one period at a time.

    Args:
        fill: The stream's ``block_into``.
        width: Values per period (0: one scalar).
    """

    def at_step(self, k: int) -> NDArray[np.float64]:
        """The row of period k (k consecutive from 0, or within the current block)."""
        return self._row(k)
