"""Joint drives: a PI velocity loop around motor, gearbox and link, discretised exactly.

Per joint, on the output shaft (inertia normalised to 1, so torques are in rad/s^2):

    theta' = omega
    omega' = Kp (b r - omega) + Ki z + sigma w    (PI torque plus a disturbance torque w)
    z'     = r - omega                            (the PI integrator: the drive's position hold)

b is the setpoint weight of the proportional term. At b = 0 (an I-P loop, the default) and
critical damping the reference-to-velocity response Ki / (s^2 + Kp s + Ki) has no zero and a
non-negative impulse response: the shaft never overshoots a commanded velocity or
acceleration, so a jog at the velocity limit stays at the limit. Disturbance rejection and the
position hold do not depend on b.

The reference r is the commanded velocity after the drive's acceleration limit; within one
block of substeps (one `step(dt)` call, up to 64 substeps) it ramps linearly from its value to
the acceleration-limited command (first-order hold), and the disturbance is held constant over
each substep (zero-order hold). For this linear system the matrix exponential gives the exact
state at every substep, so one block of n substeps is a single matrix product instead of n
small ones: this is what makes the offline simulation hundreds of times faster than real time.
The result is exact for a given sequence of step() calls; chunking the same time differently
changes only when a changed command's ramp ends (a hold at a steady command is identical).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass(frozen=True)
class DriveTuning:
    """PI velocity loop of one drive, as closed-loop natural frequency and damping."""

    bandwidth_hz: float = 20.0
    damping: float = 1.0
    setpoint_weight: float = 0.0  # b: 1 is a textbook PI (overshoots by ~15 % at damping 0.8)

    @property
    def gains(self) -> tuple[float, float]:
        wn = 2.0 * math.pi * self.bandwidth_hz
        return 2.0 * self.damping * wn, wn * wn  # Kp (1/s), Ki (1/s^2)

    @property
    def acceleration_gain_bound(self) -> float:
        """Worst-case ratio of shaft acceleration to reference acceleration.

        The shaft's acceleration is the reference's acceleration through the closed loop
        T(s) = (b Kp s + Ki) / (s^2 + Kp s + Ki); for any bounded reference acceleration it stays
        within the L1 norm of T's impulse response times that bound (1.0 for the default I-P loop
        at critical damping; 1.37 for a textbook PI at damping 0.8). The drive limits its
        reference to the acceleration limit divided by this, so the shaft keeps to the limit.
        """
        return _impulse_l1_norm(self.damping, self.setpoint_weight)


@functools.lru_cache(maxsize=16)
def _impulse_l1_norm(damping: float, setpoint_weight: float) -> float:
    """L1 norm of the impulse response of (2 z b s + 1) / (s^2 + 2 z s + 1) (independent of wn)."""
    z, b = damping, setpoint_weight
    a = np.array([[0.0, 1.0], [-1.0, -2.0 * z]])
    c = np.array([1.0, 2.0 * z * b])
    dt = 0.01
    step = expm(a * dt)
    x = np.array([0.0, 1.0])
    h = []
    for _ in range(int(60.0 / min(z, 1.0) / dt)):
        h.append(c @ x)
        x = step @ x
    h = np.abs(np.array(h))
    # |integral of h| = T(0) = 1 bounds the norm from below; the sum only approximates it.
    return max(1.0, float(np.sum(0.5 * (h[1:] + h[:-1])) * dt))


def disturbance_sigma(tuning: DriveTuning, hold_std_rad: float, substep_s: float) -> float:
    """Per-substep disturbance std that makes the drive's position hold jitter `hold_std_rad`.

    theta/w = sigma / (s^2 + Kp s + Ki); for white noise of intensity q the stationary variance
    is q / (2 Kp Ki), and a zero-order-held sample of std sigma has intensity sigma^2 h.
    """
    kp, ki = tuning.gains
    return math.sqrt(2.0 * kp * ki * hold_std_rad * hold_std_rad / substep_s)


def _substep_matrices(tuning: DriveTuning, sigma: float, h: float) -> np.ndarray:
    """Rows of expm over one substep for the augmented state [theta, omega, z, r, rdot, w]."""
    kp, ki = tuning.gains
    A = np.zeros((6, 6))
    A[0, 1] = 1.0
    A[1, 1], A[1, 2], A[1, 3], A[1, 5] = -kp, ki, kp * tuning.setpoint_weight, sigma
    A[2, 1], A[2, 3] = -1.0, 1.0
    A[3, 4] = 1.0
    return expm(A * h)[:3, :]  # (3, 6): next state from [s, r, rdot, w]


class DriveBank:
    """The four drives, advanced in blocks of equal substeps by precomputed lifted matrices."""

    def __init__(self, tunings, sigmas, substep_s: float):
        self.substep_s = substep_s
        self._joints = len(tunings)
        self._rows = [_substep_matrices(t, s, substep_s) for t, s in zip(tunings, sigmas)]
        self._lifted: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def lifted(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Matrices for a block of n substeps with the reference ramping r0 -> r1.

        Returns (theta_all, end): theta_all (n*J, inputs) gives the shaft angle of every joint at
        every substep end (substep-major), end (3*J, inputs) the full state after the block. The
        input vector is [s0 (3J, joint-major: theta, omega, z), r0 (J), r1 (J), w (n*J, substep-major)].
        """
        cached = self._lifted.get(n)
        if cached is not None:
            return cached
        J = self._joints
        n_in = 3 * J + 2 * J + n * J
        theta_all = np.zeros((n * J, n_in))
        end = np.zeros((3 * J, n_in))
        h = self.substep_s
        for j, R in enumerate(self._rows):
            Phi, g_r, g_rd, g_w = R[:, :3], R[:, 3], R[:, 4], R[:, 5]
            # State as an affine map of the inputs: S (3, n_in).
            S = np.zeros((3, n_in))
            S[:, 3 * j:3 * j + 3] = np.eye(3)
            i_r0, i_r1 = 3 * J + j, 4 * J + j
            for k in range(n):
                frac = k / n
                rdot = np.zeros(n_in)
                rdot[i_r0], rdot[i_r1] = -1.0 / (n * h), 1.0 / (n * h)
                r_k = np.zeros(n_in)
                r_k[i_r0], r_k[i_r1] = 1.0 - frac, frac
                w_k = np.zeros(n_in)
                w_k[5 * J + k * J + j] = 1.0
                S = Phi @ S + np.outer(g_r, r_k) + np.outer(g_rd, rdot) + np.outer(g_w, w_k)
                theta_all[k * J + j] = S[0]
            end[3 * j:3 * j + 3] = S
        self._lifted[n] = (theta_all, end)
        return theta_all, end
