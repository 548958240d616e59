"""Passivity of admittance gains: the four criteria, and the boundary (Z-width) they draw.

A gain pair ``(B, K)`` of the admittance [Nms/rad, Nm/rad] is passive under a criterion of
:data:`CRITERIA` when its :func:`margin` is ``>= 0``:

- ``"paper"``: the paper's eq. 4 (:func:`wristsim.continuous.paper_margin`);
- ``"exact"``: the exact continuous-time condition, ``Re Z(jw) >= 0`` for the rendered
  impedance of eq. (Z1) (:mod:`wristsim.continuous`, eqs. (R1)-(R4));
- ``"sampled"``: the sampled-data condition of the loop as the rig runs it, ``Re Z_T(w) >= 0``
  (:mod:`wristsim.sampled`, eqs. (S1)-(S2));
- ``"client"``: the boundary the rig's own optimizer client applied, eq. 4's shape with
  its own constant, ``K_y <= c B_y^2`` (eq. (P1) of :func:`client_margin`), ``c`` =
  ``passivity.client_c`` identified from the logged constrained gains
  (:mod:`wristsim.riglogs.boundary`). Not a passivity condition derived from the model: a
  fixed curve in SI, the same whatever ``cfg.control`` and ``cfg.rig`` say;
- ``"coupled"``: not passivity but coupled stability: the sampled loop coupled with every
  linear human of the set ``passivity.human_*`` is stable (:mod:`wristsim.coupled`,
  eqs. (K1)-(K4)); margin ``1 -`` the largest spectral radius of the one-period map.

:func:`zwidth` evaluates a criterion on a log grid of the (K, B) plane and finds its lower
edge; :func:`gain_grid` is the one log-spaced grid over the optimizer's gain box.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import CRITERIA, Config
from wristsim.continuous import exact_margin, paper_margin
from wristsim.coupled import coupled_margin
from wristsim.sampled import sampled_margin

__all__ = [
    "COUPLED_N_B",
    "CRITERIA",
    "MARGIN_UNITS",
    "ZWidth",
    "boundary_curves",
    "client_margin",
    "gain_grid",
    "is_passive",
    "margin",
    "zwidth",
]

FloatArray = NDArray[np.float64]

#: Unit of each criterion's :func:`margin` (``paper``'s is eq. 4's left side, only its sign
#: is meaningful).
MARGIN_UNITS: dict[str, str] = {"paper": "(eq. 4 left side)", "exact": "Nms/rad",
                                "sampled": "Nms/rad", "client": "Nm/rad",
                                "coupled": "(1 - spectral radius)"}


def client_margin(cfg: Config, B: ArrayLike, K: ArrayLike) -> FloatArray:
    """Margin of the ``client`` criterion [Nm/rad]: ``>= 0`` exactly when ``K_y <= c B_y^2``.

    ``m = c B_y^2 - K_y``                                                           (P1)

    with ``c`` = ``cfg.passivity.client_c`` [rad/(Nm s^2)], ``B_y`` [Nms/rad] and ``K_y``
    [Nm/rad] broadcast together. ``c`` is fixed in SI: it does not change with
    ``control.rate_hz`` or any other parameter of the loop.
    """
    B, K = np.asarray(B, dtype=float), np.asarray(K, dtype=float)
    return cfg.passivity.client_c * B**2 - K


def gain_grid(cfg: Config, n_B: int, n_K: int | None = None) -> tuple[FloatArray, FloatArray]:
    """Log-spaced gains over the optimizer's box ``cfg.optim``: ``(B, K)``, shapes (n_B,), (n_K,).

    ``B_i = 10^(log10 B_min + i (log10 B_max - log10 B_min) / (n_B - 1))`` [Nms/rad],
    ``i = 0..n_B-1``, both ends included (``numpy.logspace``), and likewise ``K`` [Nm/rad]
    with ``n_K`` values (default ``n_B``).
    """
    o = cfg.optim
    n_K = n_B if n_K is None else n_K
    return (np.logspace(np.log10(o.B_min), np.log10(o.B_max), n_B),
            np.logspace(np.log10(o.K_min), np.log10(o.K_max), n_K))


def margin(cfg: Config, B: ArrayLike, K: ArrayLike, criterion: str | None = None
           ) -> FloatArray:
    """Passivity margin of admittance gains; ``margin >= 0`` exactly when passive.

    Parameters
    ----------
    cfg : Config
    B, K : array_like
        Admittance damping B_y [Nms/rad] and stiffness K_y [Nm/rad], broadcast together.
    criterion : {"paper", "exact", "sampled", "client", "coupled"}, optional
        Default ``cfg.passivity.criterion``.

        - ``"paper"``: the left side of eq. 4, ``B^2 D + K (J P - D^2 k_r)`` with ``J`` the
          inertia behind the sensor (units Nm^2 s^2/rad^2 kg... as in the paper; only its
          sign is meaningful). The paper's strict ``> 0`` becomes ``>= 0`` here.
        - ``"exact"``: ``Re Z(j w*)`` [Nms/rad] where ``w*`` minimizes the numerator ``R``
          of ``Re Z`` (eqs. (R1)-(R4) of :mod:`wristsim.continuous`); its sign is exact.
        - ``"sampled"``: ``min_w Re Z_T(w)`` [Nms/rad], eq. (S2) of :mod:`wristsim.sampled`,
          ``-inf`` if the imposed-motion loop is unstable.
        - ``"client"``: ``c B^2 - K`` [Nm/rad], eq. (P1) (:func:`client_margin`).
        - ``"coupled"``: ``1 - max_h rho(M_h)`` [-], eq. (K4) of :mod:`wristsim.coupled`
          (coupled stability over the human set; "passive" then means coupled-stable).

    Returns
    -------
    ndarray of float, the broadcast shape of B and K.
    """
    criterion = cfg.passivity.criterion if criterion is None else criterion
    B, K = np.broadcast_arrays(np.asarray(B, dtype=float), np.asarray(K, dtype=float))
    if np.any(~np.isfinite(B)) or np.any(~np.isfinite(K)) or np.any(B <= 0) or np.any(K <= 0):
        raise ValueError("B [Nms/rad] and K [Nm/rad] must be finite and > 0")
    if criterion == "paper":
        return paper_margin(cfg, B, K)
    if criterion == "exact":
        return exact_margin(cfg, B, K)
    if criterion == "sampled":
        return sampled_margin(cfg, B, K)
    if criterion == "client":
        return client_margin(cfg, B, K)
    if criterion == "coupled":
        return coupled_margin(cfg, B, K)
    raise ValueError(f"unknown criterion {criterion!r}; known: {', '.join(CRITERIA)}")


def is_passive(cfg: Config, B: ArrayLike, K: ArrayLike, criterion: str | None = None
               ) -> NDArray[np.bool_]:
    """``margin(cfg, B, K, criterion) >= 0``, broadcast over ``B`` and ``K``."""
    return margin(cfg, B, K, criterion) >= 0.0


@dataclass(frozen=True)
class ZWidth:
    """Passive region of one criterion in the (K_y, B_y) plane.

    Attributes
    ----------
    K : ndarray, shape (nK,)
        Admittance stiffness values [Nm/rad].
    B_grid : ndarray, shape (nB,)
        Log-spaced admittance damping values [Nms/rad] the region was evaluated on.
    passive : ndarray of bool, shape (nK, nB)
    B_min : ndarray, shape (nK,)
        Lowest ``B`` above which every grid value is passive [Nms/rad]; NaN if the top of
        the grid is not passive. Where ``monotone`` is False the region has holes above
        ``B_min``'s complement: use ``passive``.
    monotone : ndarray of bool, shape (nK,)
        True where the passive set is exactly ``B >= B_min`` on the grid.
    """

    criterion: str
    K: FloatArray
    B_grid: FloatArray
    passive: NDArray[np.bool_]
    B_min: FloatArray
    monotone: NDArray[np.bool_]


def zwidth(cfg: Config, criterion: str | None = None, K_values: ArrayLike | None = None,
           B_range: tuple[float, float] | None = None, n_B: int = 400) -> ZWidth:
    """The passivity boundary in the (K_y, B_y) plane: lowest passive B_y for each K_y.

    Parameters
    ----------
    cfg : Config
    criterion : str, optional
        One of :data:`CRITERIA`; default ``cfg.passivity.criterion``.
    K_values : array_like, optional
        Stiffnesses [Nm/rad]; default 60 log-spaced values over the optimizer's box.
    B_range : (float, float), optional
        ``B`` grid bounds [Nms/rad]; default the optimizer's box widened 10x each way.
    n_B : int
        ``B`` grid size (log-spaced).
    """
    criterion = cfg.passivity.criterion if criterion is None else criterion
    o = cfg.optim
    K = (gain_grid(cfg, 60)[1] if K_values is None
         else np.atleast_1d(np.asarray(K_values, dtype=float)))
    lo, hi = B_range if B_range is not None else (o.B_min / 10, o.B_max * 10)
    B_grid = np.logspace(np.log10(lo), np.log10(hi), n_B)
    passive = is_passive(cfg, B_grid[None, :], K[:, None], criterion)
    # first index from the top where a non-passive value appears
    rev = passive[:, ::-1]
    n_top = np.where(rev.all(axis=1), n_B, np.argmin(rev, axis=1))   # passive run at the top
    B_min = np.where(n_top > 0, B_grid[np.clip(n_B - n_top, 0, n_B - 1)], np.nan)
    monotone = passive.sum(axis=1) == n_top
    return ZWidth(criterion, K, B_grid, passive, B_min, monotone)


def boundary_curves(cfg: Config, n_B: int = 300
                    ) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Each criterion's boundary over the optimizer's box (Z-width lower edge).

    Returns ``{criterion: (K [Nm/rad], lowest passive B [Nms/rad], NaN where none)}`` for
    every criterion of :data:`CRITERIA`, on :func:`zwidth`'s grid with ``n_B`` B values
    (``coupled``: at most :data:`COUPLED_N_B`, its eigenvalue problems being the costly
    ones). Computed once per config and ``n_B`` (the figures and views of a run share it).
    """
    return {c: (K.copy(), B.copy()) for c, (K, B) in _boundary_curves(cfg, n_B).items()}


#: The B grid of the ``coupled`` boundary in :func:`boundary_curves` (60 K values x this).
COUPLED_N_B = 80


@functools.lru_cache(maxsize=8)
def _boundary_curves(cfg: Config, n_B: int
                     ) -> dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    return {c: (z.K, z.B_min) for c in CRITERIA
            for z in [zwidth(cfg, c, n_B=min(n_B, COUPLED_N_B) if c == "coupled" else n_B)]}
