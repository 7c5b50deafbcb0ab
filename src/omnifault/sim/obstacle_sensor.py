"""The robot's obstacle sensor: noisy positions of the moving obstacles, once per control period.

The simulator knows the true motion of every obstacle (:class:`omnifault.model.Obstacle`);
the robot does not. It senses each moving obstacle's centre at the control rate with
independent Gaussian noise of ``noise.obstacle_std`` per axis (data association is given:
row ``i`` is always the same obstacle) and its tracker filters them. Static obstacles are on
the robot's map and are not sensed. The noise comes from a random stream of its own (the
run's third seed stream), so the pose sensor and the plant draw exactly what they drew
before moving obstacles existed.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from omnifault.model import Obstacle, obstacle_positions

FloatArray = NDArray[np.float64]


class ObstacleSensor:
    """Noisy centres ``z_i = c_i(t) + v_i``, ``v_i ~ N(0, std^2 I)``, of moving obstacles.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        The moving obstacles (their true motion).
    std : float
        Noise per axis [m], >= 0.
    rng : numpy.random.Generator
        Source of the noise.

    Examples
    --------
    >>> s = ObstacleSensor([Obstacle(0, 0, 0.3, vx=1.0)], 0.0, np.random.default_rng(0))
    >>> s.measure(2.0).tolist()
    [[2.0, 0.0]]
    """

    def __init__(
        self, obstacles: Sequence[Obstacle], std: float, rng: np.random.Generator
    ) -> None:
        if not np.isfinite(std) or std < 0:
            raise ValueError(f"std must be a finite number >= 0 m, got {std!r}")
        self.obstacles = tuple(obstacles)
        self.std = float(std)
        self.rng = rng

    @property
    def count(self) -> int:
        return len(self.obstacles)

    def truth(self, t: float) -> FloatArray:
        """True centres ``(M, 2)`` [m] at time ``t``."""
        return obstacle_positions(self.obstacles, [t])[0]

    def measure(self, t: float) -> FloatArray:
        """Sensed centres ``(M, 2)`` [m] at time ``t``."""
        c = self.truth(t)
        if self.std > 0:
            c = c + self.rng.normal(0.0, self.std, c.shape)
        return c
