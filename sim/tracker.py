"""The simulated laser tracker (thesis 3.2.1, 3.3.1).

It reports where an SMR really is, plus the tracker's own noise (Table 3.1 by default). Three
ways to sample: one point, N points, and distance-triggered: a timestamped point each time the
SMR has travelled `spacing_in` from the last reported point (0.01 in in the thesis, 3.4.1).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidInput, finite_vector

# Standard deviation of the lab's tracker on a fixed nest, inches (Table 3.1).
TABLE_3_1_STD_IN = (8.8317e-05, 6.12302e-05, 3.1469e-05)

# Fixed reference nests on the base plate (3.2.2, Figure 3.4), inches in the base frame.
BASE_NESTS = {
    "base1": (-4.0, -6.0, 0.25),
    "base2": (-4.0, 6.0, 0.25),
    "base3": (23.0, -6.0, 0.25),
    "base4": (23.0, 6.0, 0.25),
}


class LaserTracker:
    """Noise and sampling of the tracker; the lab tells it where the SMR truly is."""

    def __init__(self, noise_std_in=TABLE_3_1_STD_IN, seed: int = 0):
        self.noise_std_in = finite_vector("noise_std_in", noise_std_in, 3)
        if min(self.noise_std_in) < 0:
            raise InvalidInput("noise_std_in", "standard deviations must not be negative")
        self._rng = np.random.default_rng([seed, 0x7AC])
        self._std = np.asarray(self.noise_std_in)
        self._noisy = bool(self._std.any())
        self.spacing_in: float | None = None
        self._last: tuple[float, float, float] | None = None
        self._points: list[tuple[float, float, float, float]] = []

    def measure(self, true_point, n: int = 1) -> np.ndarray:
        """n noisy measurements of a point that does not move; (n, 3) inches."""
        if isinstance(n, bool) or not (isinstance(n, int) and n >= 1):
            raise InvalidInput("n", f"must be a positive whole number, got {n!r}")
        p = np.asarray(true_point, dtype=float)
        if not self._noisy:
            return np.tile(p, (n, 1))
        return p + self._rng.standard_normal((n, 3)) * self._std

    # -- distance-triggered sampling ---------------------------------------------------
    def start_distance_trigger(self, true_point, spacing_in: float = 0.01) -> None:
        """Report a point now and then one every `spacing_in` of travel (3.4.1)."""
        if not (math.isfinite(spacing_in) and spacing_in > 0):
            raise InvalidInput("spacing_in", f"must be a positive distance in inches, got {spacing_in!r}")
        self.spacing_in = float(spacing_in)
        self._last = tuple(float(v) for v in true_point)
        self._points = []

    def stop_distance_trigger(self) -> list[tuple[float, float, float, float]]:
        points = self.drain()
        self.spacing_in = None
        self._last = None
        return points

    def drain(self) -> list[tuple[float, float, float, float]]:
        """The (t_s, x_in, y_in, z_in) points reported since the last drain."""
        points, self._points = self._points, []
        return points

    def observe(self, t0: float, p0, t1: float, p1) -> None:
        """The SMR moved from p0 at t0 to p1 at t1 (straight in between): emit what triggers."""
        if self.spacing_in is None or self._last is None:
            return
        s_prev = 0.0
        while True:
            # Solve |p0 + s (p1 - p0) - last| = spacing for the first s beyond s_prev.
            dx = [p1[i] - p0[i] for i in range(3)]
            fx = [p0[i] - self._last[i] for i in range(3)]
            a = dx[0] ** 2 + dx[1] ** 2 + dx[2] ** 2
            if a == 0.0:
                return
            b = 2.0 * (fx[0] * dx[0] + fx[1] * dx[1] + fx[2] * dx[2])
            c = fx[0] ** 2 + fx[1] ** 2 + fx[2] ** 2 - self.spacing_in ** 2
            disc = b * b - 4.0 * a * c
            if disc < 0.0:
                return
            s = (-b + math.sqrt(disc)) / (2.0 * a)
            if s < s_prev - 1e-12 or s > 1.0:
                return
            point = tuple(p0[i] + s * dx[i] for i in range(3))
            t = t0 + s * (t1 - t0)
            measured = self.measure(point)[0]
            self._points.append((t, float(measured[0]), float(measured[1]), float(measured[2])))
            self._last = point
            s_prev = s
