"""The boundary the rig's own optimizer applied, identified from its constrained runs' gains.

The rig's NSGA client bounded the gains of its constrained runs by a curve of eq. 4's shape,
``K <= c B^2`` (eq. (C1) below), with constants the logs do not contain. What the logs do
contain are the gains it chose: every constrained movement's file name carries them in rig
units. :func:`read_summary_rows` reads a log folder's summary rows
(:func:`wristsim.riglogs.stats.summarize`); :func:`identify_client_boundary` takes the gains
off them and identifies ``c`` in SI, the ``passivity.client_c`` of the ``client`` criterion
(:func:`wristsim.passivity.margin`).

Method
------
1. The pairs: the distinct ``(B_rig, K_rig)`` of the rows with ``mode = "constrained"``,
   ``kind = "movement"`` and both gains known and positive, leaving out byte-identical
   copies (a surviving individual's re-saved file, ``copy_of``). In SI (rig units times
   ``T`` = :data:`~wristsim.riglogs.format.RIG_GAIN_PERIOD_S`, 0.01 s)::

       B_y = B_rig T [Nms/rad],   K_y = K_rig T [Nm/rad]

2. The ratio of each pair and the constant, the largest ratio (no logged pair breaks it)::

       r_i = K_y,i / B_y,i^2 = (K_rig,i / B_rig,i^2) / T    [rad/(Nm s^2)]         (C1)
       c = max_i r_i

3. Its spread: the *edge pairs* are those within ``edge_tolerance`` of the largest ratio,
   ``r_i >= (1 - edge_tolerance) c``; their number, their median ratio, and the ordinary
   least-squares slope of ``log10 K_y`` on ``log10 B_y`` over them::

       s = S_xy / S_xx,   se(s) = sqrt( sum_i e_i^2 / (n - 2) / S_xx )                (C2)

   with ``x = log10 B_y``, ``y = log10 K_y``, ``S_xx = sum (x - mean x)^2``,
   ``S_xy = sum (x - mean x)(y - mean y)`` and ``e_i`` the fit's residuals (NaN with fewer
   than three pairs or a single ``B``). A boundary of the form (C1) gives ``s = 2``; the
   same slope over every pair is reported too.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from wristsim.errors import InputError
from wristsim.riglogs.format import RIG_GAIN_PERIOD_S
from wristsim.riglogs.reader import read_movement_logs
from wristsim.riglogs.stats import SummaryRow, summarize

__all__ = ["ClientBoundary", "constrained_pairs", "identify_client_boundary", "loglog_slope",
           "read_summary_rows"]

#: Default relative distance from the largest ratio within which a pair is on the edge.
EDGE_TOLERANCE: float = 0.05


@dataclass(frozen=True)
class ClientBoundary:
    """``K_y <= c B_y^2`` identified from the constrained runs (module docstring, (C1)-(C2)).

    Attributes
    ----------
    c : float
        Largest ``K_y / B_y^2`` of the pairs [rad/(Nm s^2)], SI.
    c_rig : float
        The same in rig units, ``K_rig / B_rig^2`` (= ``c T``).
    B_at_c, K_at_c : float
        The pair with the largest ratio [Nms/rad], [Nm/rad].
    n_movements : int
        Constrained movements read (copies left out).
    n_pairs : int
        Distinct gain pairs among them.
    edge_tolerance : float
        Relative distance from ``c`` of the edge pairs.
    n_edge : int
        Pairs with ``r >= (1 - edge_tolerance) c``.
    edge_median, edge_min : float
        Median and smallest ratio of the edge pairs [rad/(Nm s^2)].
    median_ratio : float
        Median ratio of all pairs [rad/(Nm s^2)].
    edge_slope, edge_slope_se : float
        Slope of ``log10 K_y`` on ``log10 B_y`` over the edge pairs and its standard error,
        eq. (C2); NaN if undefined.
    all_slope, all_slope_se : float
        The same over every pair.
    period_s : float
        ``T`` [s] of the rig-to-SI mapping.
    """

    c: float
    c_rig: float
    B_at_c: float
    K_at_c: float
    n_movements: int
    n_pairs: int
    edge_tolerance: float
    n_edge: int
    edge_median: float
    edge_min: float
    median_ratio: float
    edge_slope: float
    edge_slope_se: float
    all_slope: float
    all_slope_se: float
    period_s: float = RIG_GAIN_PERIOD_S

    def as_dict(self) -> dict[str, float | int | None]:
        """JSON-ready fields (NaN as ``None``)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def read_summary_rows(root: str | Path, *, skip_bad: bool = False
                      ) -> tuple[list[SummaryRow], list[tuple[str, str]]]:
    """The summary rows of every log under the folder ``root`` and the files skipped.

    Raises
    ------
    InputError
        ``root`` is not a folder; :class:`~wristsim.riglogs.format.LogFormatError` (an
        ``InputError``) for a malformed file unless ``skip_bad``.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: not a folder")
    logs, skipped = read_movement_logs(root, skip_bad=skip_bad)
    return summarize(logs, root), skipped


def constrained_pairs(rows: Sequence[SummaryRow]) -> tuple[NDArray[np.float64], int]:
    """Distinct constrained gain pairs and the movements they come from (step 1 above).

    Returns
    -------
    pairs : ndarray, shape (n, 2)
        ``(B_rig, K_rig)`` in rig units, sorted, each pair once.
    n_movements : int
        Constrained movements with known positive gains (copies left out).
    """
    used = [(float(r.B_rig), float(r.K_rig)) for r in rows
            if r.mode == "constrained" and r.kind == "movement" and r.copy_of is None
            and r.B_rig is not None and r.K_rig is not None
            and math.isfinite(r.B_rig) and math.isfinite(r.K_rig)
            and r.B_rig > 0 and r.K_rig > 0]
    pairs = np.array(sorted(set(used)), dtype=float).reshape(-1, 2)
    return pairs, len(used)


def loglog_slope(B: NDArray[np.float64], K: NDArray[np.float64]) -> tuple[float, float]:
    """OLS slope of ``log10 K`` on ``log10 B`` and its standard error, eq. (C2).

    Parameters
    ----------
    B, K : ndarray, shape (n,)
        Damping [Nms/rad] and stiffness [Nm/rad] of the pairs, > 0 (any common scale: the
        slope is dimensionless).

    Returns
    -------
    slope, se : float
        ``(nan, nan)`` for fewer than two pairs or a single ``B``; ``se`` is NaN for two
        pairs (no residual degree of freedom).
    """
    x, y = np.log10(B), np.log10(K)
    if x.size < 2:
        return math.nan, math.nan
    dx = x - x.mean()
    sxx = float(dx @ dx)
    if sxx <= 0.0:
        return math.nan, math.nan
    slope = float(dx @ (y - y.mean())) / sxx
    if x.size < 3:
        return slope, math.nan
    resid = (y - y.mean()) - slope * dx
    return slope, math.sqrt(float(resid @ resid) / (x.size - 2) / sxx)


def identify_client_boundary(rows: Sequence[SummaryRow],
                             edge_tolerance: float = EDGE_TOLERANCE) -> ClientBoundary:
    """``c`` of ``K_y <= c B_y^2`` [rad/(Nm s^2)] from the constrained runs' gains, (C1)-(C2).

    Parameters
    ----------
    rows : sequence of SummaryRow
        The summary rows of a log folder (:func:`wristsim.riglogs.stats.summarize`); only the
        constrained optimization movements count.
    edge_tolerance : float
        A pair is on the edge when its ratio is within this fraction of the largest, in
        ``(0, 1)``.

    Raises
    ------
    InputError
        No constrained movement with known gains among the rows.
    """
    if not 0.0 < edge_tolerance < 1.0:
        raise ValueError(f"edge_tolerance = {edge_tolerance!r}: must be in (0, 1)")
    pairs, n_movements = constrained_pairs(rows)
    if not len(pairs):
        raise InputError("no constrained optimization movements with gains in their file "
                         "names (.../<name>_const/gNN_iNN_K<K>_B<B>.csv)")
    T = RIG_GAIN_PERIOD_S
    B, K = pairs[:, 0] * T, pairs[:, 1] * T
    ratio = K / B**2                                             # (C1) [rad/(Nm s^2)]
    i = int(np.argmax(ratio))
    c = float(ratio[i])
    edge = ratio >= (1.0 - edge_tolerance) * c
    s_edge = loglog_slope(B[edge], K[edge])
    s_all = loglog_slope(B, K)
    return ClientBoundary(
        c=c, c_rig=c * T, B_at_c=float(B[i]), K_at_c=float(K[i]), n_movements=n_movements,
        n_pairs=len(pairs), edge_tolerance=edge_tolerance, n_edge=int(edge.sum()),
        edge_median=float(np.median(ratio[edge])), edge_min=float(ratio[edge].min()),
        median_ratio=float(np.median(ratio)), edge_slope=s_edge[0], edge_slope_se=s_edge[1],
        all_slope=s_all[0], all_slope_se=s_all[1], period_s=T)
