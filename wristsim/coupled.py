r"""Coupled stability with a bounded human (criterion ``"coupled"``).

Passivity asks the robot to be safe against *every* passive environment. On the rig identified
from the paper's logs (100 Hz, 3 periods of lag, almost no viscous damping) no gain pair of the
box is passive in the sampled sense (:mod:`wristsim.sampled`), yet the subjects ran hundreds of
movements stably: the loop they closed included their own hand. The criterion here asks
instead that the sampled-data loop coupled with a *linear human* be stable for every human in
a stated, bounded set (coupled stability, Colgate & Hogan 1988; complementary stability,
Buerger & Hogan 2007; bounded-impedance absolute stability, Haddadi & Hashtrudi-Zaad 2010).

The coupled loop
----------------
Continuous plant, state ``s = (q, qd, x, xd)``: the handler angle ``q`` [rad] (motor, gearbox
and handler rigid: inertia ``J_m`` behind the flange sensor, ``J_h`` in front of it,
``J = J_m + J_h``), and the hand angle ``x`` [rad] about the wrist axis (inertia ``J_x``),
held through the grip (``K_g``, ``B_g``) and tied to the forearm by the wrist (``K_w``,
``B_w``, co-contraction included: the muscle impedance about the plan acts on the hand as a
spring-damper to the ground; the plan itself is an input and does not enter stability),
eq. (K1):

.. math::

    J \ddot q &= k_r v - b \dot q + g, \qquad g = K_g (x - q) + B_g (\dot x - \dot q), \\
    J_x \ddot x &= -g - K_w x - B_w \dot x,

with ``v`` the motor-side torque [Nm] held by the drive over the period and ``b`` the viscous
damping behind the sensor (the Coulomb friction is left out: a linear criterion). The flange
sensor reads the torque the handler passes to the motor, eq. (K2):

.. math::

    \tau = J_m \ddot q + b \dot q - k_r v = \frac{J_m g - J_h (k_r v - b \dot q)}{J}.

Sampled at ``t_k = k T`` (``T = 1/control.rate_hz``) with the torque the drive held over the
period before (``v_{k-1}``), as :mod:`wristsim.sampled` does, the encoder angle ``theta_k =
q(t_k)`` and ``tau_k`` enter :class:`wristsim.control.AdmittanceController`'s recursion
(eqs. (C1)-(C4): torque low-pass, Tustin admittance, PD, ``d`` periods of delay; the current
clamp and the encoder quantization are left out), whose output ``v_k = u_{k-d}`` is held over
``[t_k, t_{k+1})``. Over one period the plant moves by its exact zero-order-hold map,
eq. (K3): ``s_{k+1} = Phi s_k + Gamma v_k`` with ``[[Phi, Gamma], [0, 1]] = expm([[A, B_v],
[0, 0]] T)``. The controller's memory (``tf_{k-1}``, ``y_{k-1}``, ``theta_{k-1}``,
``e_{k-1}``, ``u_{k-1} .. u_{k-1-d}``) and ``s_k`` make the state ``z_k`` of the one-period
map ``z_{k+1} = M z_k`` (:func:`one_period_map`), built from the controller's own coefficient
functions (:func:`wristsim.control.admittance_coefficients`,
:func:`wristsim.control.sensor_filter_alpha`), so that the analysis and the running code
cannot drift.

The verdict, eq. (K4): the loop with human ``h`` is stable iff the spectral radius
``rho(M_h) < 1``; the criterion's ``margin`` is ``1 - max_h rho(M_h)`` over the set
(dimensionless; ``>= 0`` counts as stable, as every criterion's ``margin >= 0`` counts as
passive), and the human attaining the maximum is the *worst human*.

The human set
-------------
Five intervals in SI (``passivity.human_hand_inertia``, ``human_grip_stiffness``,
``human_grip_damping``, ``human_wrist_stiffness``, ``human_wrist_damping``; the wrist's include
co-contraction). It is searched on a grid of ``passivity.human_levels`` values per interval,
log-spaced, ends included (``2``: the 32 corners). Whether the corners suffice is a property
of the model, not a theorem: ``tests/test_coupled.py`` compares the corners with a denser
grid across the box and reports where the worst case lies.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from wristsim.config import Config
from wristsim.continuous import plant_parameters
from wristsim.control import admittance_coefficients, sensor_filter_alpha

__all__ = [
    "HUMAN_KEYS",
    "CoupledVerdict",
    "coupled_margin",
    "coupled_verdict",
    "human_set",
    "one_period_map",
    "plant_map",
]

FloatArray = NDArray[np.float64]

#: The human's five parameters, in the order of a human vector, with the config key of each
#: interval (``passivity.<key>``) and its unit.
HUMAN_KEYS: tuple[tuple[str, str, str], ...] = (
    ("hand_inertia", "human_hand_inertia", "kg m^2"),
    ("grip_stiffness", "human_grip_stiffness", "Nm/rad"),
    ("grip_damping", "human_grip_damping", "Nms/rad"),
    ("wrist_stiffness", "human_wrist_stiffness", "Nm/rad"),
    ("wrist_damping", "human_wrist_damping", "Nms/rad"),
)


def human_set(cfg: Config, levels: int | None = None) -> FloatArray:
    """The humans searched, shape ``(n, 5)`` in the order of :data:`HUMAN_KEYS` [SI].

    ``levels`` values per interval (default ``passivity.human_levels``), log-spaced with both
    ends; an interval whose ends are equal contributes one value.
    """
    levels = cfg.passivity.human_levels if levels is None else int(levels)
    axes = []
    for _, key, _ in HUMAN_KEYS:
        lo, hi = getattr(cfg.passivity, key)
        axes.append(np.array([lo]) if lo == hi else np.geomspace(lo, hi, levels))
    return np.array(list(itertools.product(*axes)), dtype=float)


def plant_map(cfg: Config, humans: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray,
                                                       FloatArray]:
    """Per human, the plant's one-period map and sensor row, eqs. (K1)-(K3).

    Returns ``Phi`` (n, 4, 4), ``Gamma`` (n, 4) [per Nm of motor-side torque], ``C_tau``
    (n, 4) and ``D_tau`` (n,): ``tau_k = C_tau s_k + D_tau v_{k-1}`` [Nm].
    """
    h = np.atleast_2d(np.asarray(humans, dtype=float))
    Jm, Jh, b, kr, _, _ = plant_parameters(cfg)
    J = Jm + Jh
    Jx, Kg, Bg, Kw, Bw = (h[:, i] for i in range(5))
    n = h.shape[0]
    A = np.zeros((n, 5, 5))                 # augmented with the held input (ZOH)
    A[:, 0, 1] = 1.0
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = -Kg / J, -(b + Bg) / J, Kg / J, Bg / J
    A[:, 1, 4] = kr / J
    A[:, 2, 3] = 1.0
    A[:, 3, 0], A[:, 3, 1] = Kg / Jx, Bg / Jx
    A[:, 3, 2], A[:, 3, 3] = -(Kg + Kw) / Jx, -(Bg + Bw) / Jx
    E = expm(A * cfg.control.period)
    grip = np.stack([-Kg, -Bg, Kg, Bg], axis=-1)
    C_tau = (Jm * grip + Jh * b * np.array([0.0, 1.0, 0.0, 0.0])) / J
    D_tau = np.full(n, -Jh * kr / J)
    return E[:, :4, :4], E[:, :4, 4], C_tau, D_tau


def one_period_map(cfg: Config, B: ArrayLike, K: ArrayLike, humans: ArrayLike
                   ) -> FloatArray:
    """The coupled loop's one-period map ``M`` (module docstring), shape ``(nH, nG, n, n)``.

    ``B``, ``K`` [Nms/rad, Nm/rad] broadcast to ``nG`` gain pairs; ``humans`` (nH, 5).
    State order: ``s`` (4), ``tf``, ``y``, ``theta``, ``e`` (the previous tick's), then
    ``u_{k-1} .. u_{k-1-d}``.
    """
    c = cfg.control
    B, K = np.broadcast_arrays(np.atleast_1d(np.asarray(B, float)),
                               np.atleast_1d(np.asarray(K, float)))
    B, K = B.ravel(), K.ravel()
    Phi, Gam, Ct, Dt = plant_map(cfg, humans)
    _, _, _, _, P, D = plant_parameters(cfg)
    T, d = c.period, c.delay_samples
    b0, b1, a0, a1 = admittance_coefficients(c.admittance_form, B, K, T)
    alpha = sensor_filter_alpha(cfg.sensor.cutoff_hz, T)
    nH, nG, n = Phi.shape[0], B.size, 8 + d + 1
    TF, Y, TH, E, U0 = 4, 5, 6, 7, 8                # indices of the memory in z
    shape = (nH, nG, n)

    def unit(i: int) -> FloatArray:
        r = np.zeros(shape)
        r[..., i] = 1.0
        return r

    tau = np.zeros(shape)
    tau[..., :4] = Ct[:, None, :]
    tau[..., U0 + d] += Dt[:, None]                  # v_{k-1} = u_{k-1-d}
    theta = unit(0)
    tf = alpha * unit(TF) + (1.0 - alpha) * tau                                   # (C1)
    y = ((b0 / a0)[None, :, None] * tf + (b1 / a0)[None, :, None] * unit(TF)
         - (a1 / a0)[None, :, None] * unit(Y))                                    # (C2)
    e = y - theta
    if c.derivative_on == "error":                                                # (C3)
        u = P * e + D * (e - unit(E)) / T
    else:
        u = P * e - D * (theta - unit(TH)) / T
    v = u if d == 0 else unit(U0 + d - 1)                                         # (C4)
    M = np.zeros((nH, nG, n, n))
    M[..., :4, :4] = Phi[:, None]                                                  # (K3)
    M[..., :4, :] += Gam[:, None, :, None] * v[..., None, :]
    M[..., TF, :], M[..., Y, :], M[..., TH, :], M[..., E, :] = tf, y, theta, e
    M[..., U0, :] = u
    for j in range(1, d + 1):
        M[..., U0 + j, :] = unit(U0 + j - 1)
    return M


@dataclass(frozen=True)
class CoupledVerdict:
    """Per gain pair: the margin ``1 - max_h rho`` [-] and the worst human (5 values, SI, in
    the order of :data:`HUMAN_KEYS`)."""

    margin: FloatArray
    worst_human: FloatArray


def coupled_verdict(cfg: Config, B: ArrayLike, K: ArrayLike, humans: ArrayLike | None = None,
                    chunk: int = 4096) -> CoupledVerdict:
    """Coupled stability of gain pairs over a set of humans, eq. (K4).

    Parameters
    ----------
    cfg : Config
        Rig, controller and the human set (``passivity.human_*``).
    B, K : array_like
        Admittance damping [Nms/rad] and stiffness [Nm/rad], broadcast together.
    humans : array_like, optional
        ``(n, 5)`` humans [SI]; default :func:`human_set`.
    chunk : int
        Gain pairs per batch of eigenvalue problems (memory, not results).

    Returns
    -------
    CoupledVerdict
        ``margin`` and ``worst_human`` in the broadcast shape of ``B``, ``K`` (plus a last
        axis of 5 for the human).
    """
    B, K = np.broadcast_arrays(np.asarray(B, float), np.asarray(K, float))
    shape = B.shape
    Bf, Kf = B.ravel(), K.ravel()
    H = human_set(cfg) if humans is None else np.atleast_2d(np.asarray(humans, float))
    rho = np.empty((H.shape[0], Bf.size))
    for i in range(0, Bf.size, chunk):
        M = one_period_map(cfg, Bf[i:i + chunk], Kf[i:i + chunk], H)
        rho[:, i:i + chunk] = np.abs(np.linalg.eigvals(M)).max(axis=-1)
    worst = np.argmax(rho, axis=0)
    margin = 1.0 - rho[worst, np.arange(Bf.size)]
    return CoupledVerdict(margin.reshape(shape), H[worst].reshape(*shape, 5))


def coupled_margin(cfg: Config, B: ArrayLike, K: ArrayLike) -> FloatArray:
    """The ``coupled`` criterion's margin ``1 - max_h rho(M_h)`` [-], eq. (K4)."""
    return coupled_verdict(cfg, B, K).margin
