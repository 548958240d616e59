"""The discrete-time admittance and PD position loop: the one controller of the project.

The simulator (:mod:`wristsim.sim.movements`) and the hardware loop (``hardware``) both call
:class:`AdmittanceController`; the ``sampled`` passivity criterion
(:func:`wristsim.passivity.margin`) evaluates the discrete transfer functions built from the
same coefficient functions defined here, so the analysis and the running code cannot drift.

One controller tick ``k`` (period ``T = 1/control.rate_hz``), all angles at the handler:

1. Torque low-pass, eq. (C1): ``tf_k = alpha tf_{k-1} + (1 - alpha) tau_k``,
   ``alpha = exp(-2 pi f_c T)`` (``sensor.cutoff_hz = 0``: ``alpha = 0``, no filter).
2. Admittance, Tustin discretization of ``Y_c(s)`` (``control.admittance_form``), eq. (C2):
   ``a0 y_k = b0 tf_k + b1 tf_{k-1} - a1 y_{k-1}`` with

   - ``spring_damper``: ``Y_c = 1/(B s + K)``, i.e. the trapezoidal update of
     ``B dy/dt + K y = tau``: ``a0 = B + K T/2``, ``a1 = K T/2 - B``, ``b0 = b1 = T/2``;
   - ``paper``: ``Y_c = s/(B s + K)`` (paper, Sec. III-A): ``b0 = 1``, ``b1 = -1``.

3. PD on the error ``e_k = y_k - theta_k`` (motor-side gains, backward-difference
   derivative), eq. (C3):

   - ``derivative_on = "error"``: ``u_k = P e_k + D (e_k - e_{k-1})/T``;
   - ``derivative_on = "measurement"``: ``u_k = P e_k - D (theta_k - theta_{k-1})/T``.

4. Delay and drive, eq. (C4): the motor-side torque applied during ``[kT, (k+1)T)`` is
   ``k_t clip(u_{k-d}/k_t, -I_max, I_max)`` with ``d = control.delay_samples``, held by a
   zero-order hold. The handler sees ``k_r`` times it.

Signs: ``tau`` is the flange torque the handler transmits to the motor (positive when the
human pushes the handler towards +q); ``theta`` is the handler angle [rad].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config

__all__ = [
    "AdmittanceController",
    "admittance_coefficients",
    "sensor_filter_alpha",
]

FloatArray = NDArray[np.float64]


def sensor_filter_alpha(cutoff_hz: float, period_s: float) -> float:
    """Pole of the first-order torque low-pass, eq. (C1): ``exp(-2 pi f_c T)``; 0 if no filter."""
    if cutoff_hz <= 0.0:
        return 0.0
    return float(np.exp(-2.0 * np.pi * cutoff_hz * period_s))


def admittance_coefficients(form: str, B: ArrayLike, K: ArrayLike, period_s: float
                            ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Coefficients ``(b0, b1, a0, a1)`` of the Tustin admittance, eq. (C2).

    ``A(z) = (b0 + b1 z^-1) / (a0 + a1 z^-1)`` maps the filtered torque [Nm] to the
    reference shift ``q_Y`` [rad].

    Parameters
    ----------
    form : {"spring_damper", "paper"}
        ``Y_c(s) = 1/(B s + K)`` or ``s/(B s + K)``.
    B, K : array_like
        Admittance damping B_y [Nms/rad] and stiffness K_y [Nm/rad]; broadcast together.
    period_s : float
        Controller period T [s].
    """
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    half_kt = 0.5 * K * period_s
    a0 = B + half_kt
    a1 = half_kt - B
    if form == "spring_damper":
        b0 = np.full_like(a0, 0.5 * period_s)
        b1 = b0.copy()
    elif form == "paper":
        b0 = np.ones_like(a0)
        b1 = -b0
    else:
        raise ValueError(f"unknown admittance form {form!r}")
    return b0, b1, a0, a1


class AdmittanceController:
    """Vectorized discrete admittance + PD loop over N worlds, eqs. (C1)-(C4).

    Pure: measurements in, motor command out; no simulator or bus import.

    Parameters
    ----------
    cfg : Config
        Uses ``rig``, ``control`` and ``sensor.cutoff_hz``.
    B, K : array_like, shape (N,) or scalar
        Admittance damping [Nms/rad] and stiffness [Nm/rad] per world.
    n : int, optional
        Number of worlds, when B and K are scalars.
    delay_samples : int, optional
        Periods ``d`` of command delay the controller adds itself, eq. (C4); default
        ``control.delay_samples``. A plant with a lag of its own (a real drive on a bus) takes
        only the remainder, so that the loop's total lag is the configured one
        (:func:`hardware.loop.run_movement`).
    """

    def __init__(self, cfg: Config, B: ArrayLike, K: ArrayLike, n: int | None = None,
                 delay_samples: int | None = None) -> None:
        c, rig = cfg.control, cfg.rig
        B = np.atleast_1d(np.asarray(B, dtype=float))
        K = np.atleast_1d(np.asarray(K, dtype=float))
        size = int(np.broadcast_shapes(B.shape, K.shape, (n,) if n else (1,))[0])
        self.n = size
        self.B = np.broadcast_to(B, (size,)).copy()
        self.K = np.broadcast_to(K, (size,)).copy()
        if np.any(~np.isfinite(self.B)) or np.any(self.B <= 0) or np.any(self.K <= 0):
            raise ValueError("admittance gains B [Nms/rad] and K [Nm/rad] must be finite and > 0")
        self.T = c.period
        self.kp, self.kd = c.kp, c.kd
        self.on_error = c.derivative_on == "error"
        self.delay = c.delay_samples if delay_samples is None else int(delay_samples)
        if self.delay < 0:
            raise ValueError(f"delay_samples must be >= 0, got {self.delay}")
        self.k_t = rig.torque_constant
        self.i_max = rig.current_limit
        self.alpha = sensor_filter_alpha(cfg.sensor.cutoff_hz, self.T)
        b0, b1, a0, a1 = admittance_coefficients(c.admittance_form, self.B, self.K, self.T)
        self._b0, self._b1, self._a1 = b0 / a0, b1 / a0, a1 / a0
        self.reset()

    def reset(self, theta0: ArrayLike = 0.0) -> None:
        """Start at rest at handler angle ``theta0`` [rad] with zero torque history."""
        z = np.zeros(self.n)
        self.theta_prev = np.broadcast_to(np.asarray(theta0, dtype=float), (self.n,)).copy()
        self.tf_prev = z.copy()
        self.y_prev = z.copy()
        self.e_prev = -self.theta_prev
        self._queue = np.zeros((self.delay + 1, self.n))
        self._head = 0

    @property
    def q_ref(self) -> FloatArray:
        """The admittance's latest reference shift ``q_Y = y_k`` [rad]."""
        return self.y_prev

    def step(self, theta: ArrayLike, tau: ArrayLike) -> FloatArray:
        """One tick: encoder angle [rad] and torque sample [Nm] in, motor-side torque [Nm] out.

        The returned torque is the one to hold during the coming period (``u_{k-d}``,
        already clipped by the drive's current limit).
        """
        theta = np.asarray(theta, dtype=float)
        tau = np.asarray(tau, dtype=float)
        tf = self.alpha * self.tf_prev + (1.0 - self.alpha) * tau                   # (C1)
        y = self._b0 * tf + self._b1 * self.tf_prev - self._a1 * self.y_prev        # (C2)
        e = y - theta
        if self.on_error:                                                           # (C3)
            u = self.kp * e + self.kd * (e - self.e_prev) / self.T
        else:
            u = self.kp * e - self.kd * (theta - self.theta_prev) / self.T
        self.tf_prev, self.y_prev, self.e_prev, self.theta_prev = tf, y, e, theta
        # ring buffer of d+1 commands: write u_k, read u_{k-d}                      (C4)
        self._queue[self._head] = u
        self._head = (self._head + 1) % (self.delay + 1)
        current = np.clip(self._queue[self._head] / self.k_t, -self.i_max, self.i_max)
        return self.k_t * current
