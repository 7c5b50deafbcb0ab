"""The tracking-weight policy of the NMPC: heading released while a wheel is degraded.

A base with a failed, partial or stuck wheel is non-holonomic: it has to turn to move in
most directions, so holding the heading fights the translation. While the model is
degraded the heading weights of ``Q`` and ``Q_t`` are multiplied by
``settings.fault_heading_scale``. The NMPC and the benchmark's scorers use these functions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnifault.control.settings import NMPCSettings

FloatArray = NDArray[np.float64]


def is_degraded(gamma: ArrayLike, offset: ArrayLike | None = None) -> bool:
    """Some wheel is not fully effective (``gamma_j < 1``) or has a stuck offset.

    >>> is_degraded([1.0, 1.0, 1.0]), is_degraded([1.0, 0.5, 1.0]), is_degraded([1, 1], [0, 2])
    (False, True, True)
    """
    g = np.asarray(gamma, dtype=float)
    if bool((g < 1.0).any()):
        return True
    return offset is not None and bool((np.asarray(offset, dtype=float) != 0.0).any())


def tracking_weights(settings: NMPCSettings, degraded: bool) -> FloatArray:
    """Diagonal tracking weights ``[x, y, phi]`` per stage, shape (N+1, 3).

    Rows ``0..N-1`` are ``settings.state_weight``, row ``N`` is ``settings.terminal_weight``;
    with ``degraded`` both heading weights are scaled by ``settings.fault_heading_scale``.

    >>> s = NMPCSettings(horizon=2, fault_heading_scale=0.1)
    >>> tracking_weights(s, True).tolist()
    [[10.0, 10.0, 0.05], [10.0, 10.0, 0.05], [30.0, 30.0, 0.1]]
    """
    sw = np.asarray(settings.state_weight, dtype=float).copy()
    tw = np.asarray(settings.terminal_weight, dtype=float).copy()
    if degraded:
        sw[2] *= settings.fault_heading_scale
        tw[2] *= settings.fault_heading_scale
    return np.vstack([np.tile(sw, (settings.horizon, 1)), tw])
