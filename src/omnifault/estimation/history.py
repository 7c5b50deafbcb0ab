"""The record of a detector run that the information bound needs (:mod:`.bound`).

:class:`BoundHistory` grows with the run: each step writes its time, command, decided pose and
whether the measurement was used into preallocated arrays (amortised O(1), no allocation but the
doubling of the capacity); :meth:`BoundHistory.view` hands the record out without a copy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HistoryView:
    """Recorded steps: ``t (K,)`` end of interval [s], ``omega (K, n)`` command,
    ``q_prev (K, 3)`` decided pose at the start of the interval, ``used (K,)`` measurement used;
    ``P0 (3, 3)`` the pose covariance at reset."""

    t: FloatArray
    omega: FloatArray
    q_prev: FloatArray
    used: NDArray[np.bool_]
    P0: FloatArray


class BoundHistory:
    """Growing record of the steps of a detector run."""

    def __init__(self, n_wheels: int, capacity: int = 1024) -> None:
        self.n = n_wheels
        self._alloc(capacity)
        self.size = 0
        self.P0 = np.zeros((3, 3))

    def _alloc(self, cap: int) -> None:
        self._t = np.zeros(cap)
        self._w = np.zeros((cap, self.n))
        self._q = np.zeros((cap, 3))
        self._u = np.zeros(cap, dtype=bool)

    def clear(self, P0: FloatArray) -> None:
        self.size = 0
        self.P0 = np.array(P0, dtype=float)

    def append(self, t: float, omega: FloatArray, q_prev: FloatArray, used: bool) -> None:
        k = self.size
        if k == self._t.size:
            old = (self._t, self._w, self._q, self._u)
            self._alloc(2 * k)
            for new, o in zip((self._t, self._w, self._q, self._u), old, strict=True):
                new[:k] = o
        self._t[k] = t
        self._w[k] = omega
        self._q[k] = q_prev
        self._u[k] = used
        self.size = k + 1

    def view(self) -> HistoryView:
        k = self.size
        return HistoryView(self._t[:k], self._w[:k], self._q[:k], self._u[:k], self.P0)
