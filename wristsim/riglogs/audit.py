r"""Which controller produced each movement's logged current: the per-movement audit.

The rig's files say nothing about the controller that ran; whole stretches of an optimization
may have run with the admittance switched off, or with another inner P, and would enter
Table I, the identification and the prediction as if the optimizer had measured its gains.
:func:`audit_logs` classifies every movement from its own signals.

Per file: three regressions, eqs. (A1)-(A3)
-------------------------------------------
The law, gain mapping and lag ``d`` are :func:`wristsim.riglogs.sysid.identify_controller`'s
(the rig's logs: the ``spring_damper``/``rig-2021`` recursion on the gains x 0.01 s, 3 rows).
With ``y`` the admittance's reference shift computed from the logged torque at the file's
gains and the rows of :mod:`~wristsim.riglogs.sysid` (the first ``SKIP_ROWS`` left out, and
the rows at a clamp plateau), the measured current ``i`` is regressed on

.. math::

    i_k &= P\,(y_{k-d} - q_{k-d}) - D\,\dot q_{k-d} + c + e\,\rho^k
        \qquad &(A1)\ \text{admittance, eq. (I1)} \\
    i_k &= -P\,q_{k-d} - D\,\dot q_{k-d} + c
        \qquad &(A2)\ \text{admittance off: PD to zero} \\
    i_k &= a\,y_{k-d} - p\,q_{k-d} - D\,\dot q_{k-d} + c + e\,\rho^k
        \qquad &(A3)\ \text{both}

(A3) holds both laws: its admittance weight ``w = a / p`` is 1 under (A1) and 0 under (A2).
The admittance term's share of the current, ``h = p^2 var(y) / var(i)`` over the fitted rows,
says whether the file can tell them apart: with a stiff admittance ``y`` is small against
``q`` and both laws fit alike.

The classification rule
-----------------------
1. No current, velocity or gains: not audited (``controller = None``).
2. The law. ``ambiguous`` if ``h <`` :data:`SHARE_MIN` (5 %): the admittance term carries less
   of the current than the residual's size on the rig's files (the D term on a velocity
   quantized to 0.9 rad/s steps, the current loop), so neither r2 nor ``w`` can rank the laws;
   the movement is then also the same with the admittance on or off. Else (A1) if
   ``|w - 1| <=`` :data:`WEIGHT_TOL` and (A1)'s ``r2 >=`` :data:`R2_LAW`; (A2) if
   ``|w| <= WEIGHT_TOL`` and (A2)'s ``r2 >= R2_LAW``; else ``other`` (another law).
   ``WEIGHT_TOL = 0.3`` is over twice the largest distance of ``w`` from 1 on the paper's
   files with ``h >= SHARE_MIN`` (0.88..1.11); ``R2_LAW = 0.95``: the admittance law explains
   at least 0.975 of every paper file's current (0.990 at the identified P), a PD to zero at
   least 0.99 of an admittance-off file's.
3. (A2): ``pd-only``, with (A2)'s P, D and r2.
4. (A1) or ``ambiguous``: ``other`` if (A1)'s ``P`` is more than
   ``max(P_REL_TOL P_ref, P_SD_TOL s_ref)`` from the identified ``P_ref`` (another inner P,
   e.g. the softer controller of 31 Aug 2021, a quarter of it), else ``admittance`` or
   ``ambiguous``. ``P_ref`` is the median of (A1)'s ``P`` over the files of the (A1) law
   with ``h >= SHARE_MIN``, ``s_ref`` their per-file spread (1.4826 x the median absolute
   deviation: a minority of other P's moves neither); :data:`P_REL_TOL` = 10 % and
   :data:`P_SD_TOL` = 4: the identified P varies by 0.3 % (robust sd) from file to file on
   the paper's folder, the other P is 75 % away. Without such files there is no ``P_ref``
   and no P test.

The reference is the folder's own: its majority's admittance. ``--controller admittance``
keeps :data:`KEPT`: ``admittance``, and ``ambiguous`` (the identified P; with or without the
admittance the same current, the stiff admittance's). A run (folder) whose audited files mix
``admittance``, ``pd-only`` and ``other`` is reported by :func:`run_warnings`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from wristsim.riglogs.format import MovementLog
from wristsim.riglogs.sysid import (
    SKIP_ROWS,
    SysidError,
    _clamped,
    _law,
    _nominal_period,
    _r2,
    _usable,
    identify_controller,
    log_gains,
)

if TYPE_CHECKING:
    from wristsim.riglogs.stats import SummaryRow

__all__ = ["CLASSES", "KEPT", "P_REL_TOL", "P_SD_TOL", "R2_LAW", "SHARE_MIN", "WEIGHT_TOL", "Audit",
           "FileFit", "MovementAudit", "Reference", "audit_logs", "fit_laws", "left_out",
           "run_warnings"]

FloatArray = NDArray[np.float64]

CLASSES = ("admittance", "pd-only", "other", "ambiguous")
#: The classes ``--controller admittance`` keeps (rule 4).
KEPT = ("admittance", "ambiguous")
#: Smallest r2 with which a law explains a file's current (rule 3).
R2_LAW = 0.95
#: Largest distance of the admittance weight w from 1 (admittance) or 0 (PD only) (rule 3).
WEIGHT_TOL = 0.3
#: Smallest share of the current's variance the admittance term must carry (rule 2).
SHARE_MIN = 0.05
#: Relative and per-file-sd tolerances of P against the identified P (rule 4).
P_REL_TOL = 0.10
P_SD_TOL = 4.0


@dataclass(frozen=True)
class FileFit:
    """The three regressions of one file, eqs. (A1)-(A3); P in mA/rad, D in mA/(rad/s).

    ``weight`` is (A3)'s ``w = a / p`` [-], ``share`` the admittance term's share ``h`` [-];
    ``n_rows`` the rows fitted.
    """

    r2_admittance: float
    P_admittance: float
    D_admittance: float
    r2_pd: float
    P_pd: float
    D_pd: float
    r2_free: float
    weight: float
    share: float
    n_rows: int


@dataclass(frozen=True)
class MovementAudit:
    """One file's class (module docstring) and the fit of its class's law.

    ``P_mA_per_rad``, ``D_mA_per_rad_s`` and ``r2`` are (A1)'s for ``admittance`` and
    ``ambiguous``, (A2)'s for ``pd-only``, the better-fitting law's for ``other``; None
    when the file is not audited.
    """

    path: str
    controller: str | None
    P_mA_per_rad: float | None
    D_mA_per_rad_s: float | None
    r2: float | None
    reason: str
    fit: FileFit | None


@dataclass(frozen=True)
class Reference:
    """The identified controller the files are compared with: law, gain map, lag [rows],
    the median P [mA/rad], its per-file spread and the tolerance of rule 4, and the number
    of files with (A1)'s law."""

    law: str
    gain_map: str
    delay_samples: int
    P_mA: float
    P_mA_sd: float
    P_tol_mA: float
    n_files: int


@dataclass(frozen=True)
class Audit:
    """:func:`audit_logs`' result: the reference (None if no file could be fitted) and one
    :class:`MovementAudit` per log, in the logs' order."""

    reference: Reference | None
    movements: list[MovementAudit]

    @property
    def controllers(self) -> list[str | None]:
        return [m.controller for m in self.movements]


def _lstsq(X: FloatArray, y: FloatArray) -> tuple[FloatArray, float]:
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return coef, _r2(y, X @ coef)


def fit_laws(log: MovementLog, law: str, gain_map: str, d: int) -> FileFit | None:
    """Fit eqs. (A1)-(A3) to one file at lag ``d`` [rows]; None if it cannot be fitted."""
    gains = log_gains(log, gain_map)
    if not _usable(log) or gains is None:
        return None
    b, a = _law(law, *gains, _nominal_period(log))
    y = lfilter(b, a, log.tau)
    n = len(log)
    decay = (-a[1]) ** np.arange(n, dtype=float)
    one = np.ones(n)
    rows = slice(SKIP_ROWS, n - d)
    target = log.current[SKIP_ROWS + d:]
    free = np.column_stack([y, -log.q, -log.qvel, one, decay])[rows]
    coef, _ = _lstsq(free, target)
    level = _clamped(target, free @ coef)
    keep = (np.abs(target) < level * (1.0 - 1e-9) if level is not None
            else np.ones(target.size, dtype=bool))
    target, free = target[keep], free[keep]
    adm = np.column_stack([free[:, 0] + free[:, 1], free[:, 2:]])
    pd = free[:, 1:4]
    c_free, r2_free = _lstsq(free, target)
    c_adm, r2_adm = _lstsq(adm, target)
    c_pd, r2_pd = _lstsq(pd, target)
    var_i = float(np.var(target))
    share = c_free[1] ** 2 * float(np.var(free[:, 0])) / var_i if var_i > 0 else 0.0
    weight = c_free[0] / c_free[1] if c_free[1] != 0 else float("nan")
    return FileFit(r2_admittance=r2_adm, P_admittance=c_adm[0] * 1e3,
                   D_admittance=c_adm[1] * 1e3, r2_pd=r2_pd, P_pd=c_pd[0] * 1e3,
                   D_pd=c_pd[1] * 1e3, r2_free=r2_free, weight=float(weight),
                   share=float(share), n_rows=int(target.size))


def _law_of(f: FileFit) -> str:
    """Rule 3: ``"admittance"``, ``"pd-only"`` or ``"other"`` by the law alone."""
    if abs(f.weight - 1.0) <= WEIGHT_TOL and f.r2_admittance >= R2_LAW:
        return "admittance"
    if abs(f.weight) <= WEIGHT_TOL and f.r2_pd >= R2_LAW:
        return "pd-only"
    return "other"


def _reference(fits: Sequence[FileFit | None], law: str, gain_map: str, d: int
               ) -> Reference | None:
    P = np.array([f.P_admittance for f in fits
                  if f is not None and f.share >= SHARE_MIN and _law_of(f) == "admittance"])
    if P.size == 0:
        return None
    med = float(np.median(P))
    sd = 1.4826 * float(np.median(np.abs(P - med)))
    return Reference(law=law, gain_map=gain_map, delay_samples=d, P_mA=med, P_mA_sd=sd,
                     P_tol_mA=max(P_REL_TOL * abs(med), P_SD_TOL * sd), n_files=int(P.size))


def _classify(path: str, f: FileFit | None, ref: Reference | None) -> MovementAudit:
    """Rules 1-4 of the module docstring for one file."""
    if f is None:
        return MovementAudit(path, None, None, None, None,
                             "not audited: no current, velocity or admittance gains", None)
    r2s = f"r2 {f.r2_admittance:.4f} admittance, {f.r2_pd:.4f} PD only"
    adm = (f.P_admittance, f.D_admittance, f.r2_admittance)
    kind = "ambiguous" if f.share < SHARE_MIN else _law_of(f)
    if kind == "pd-only":
        return MovementAudit(path, "pd-only", f.P_pd, f.D_pd, f.r2_pd,
                             f"admittance weight {f.weight:.2f} ~ 0: PD to zero ({r2s})", f)
    if kind == "other":
        best = adm if f.r2_admittance >= f.r2_pd else (f.P_pd, f.D_pd, f.r2_pd)
        return MovementAudit(path, "other", *best,
                             f"neither law: admittance weight {f.weight:.2f}, {r2s}", f)
    law = (f"the admittance term carries {f.share:.1%} of the current's variance "
           f"(< {SHARE_MIN:.0%}): the laws fit alike ({r2s})" if kind == "ambiguous"
           else f"identified law, admittance weight {f.weight:.2f}")
    if ref is None:
        return MovementAudit(path, kind, *adm, law + "; no identified P to compare", f)
    if abs(f.P_admittance - ref.P_mA) > ref.P_tol_mA:
        return MovementAudit(path, "other", *adm,
                             f"{law}; but P {f.P_admittance:.0f} mA/rad is "
                             f"{f.P_admittance / ref.P_mA:.0%} of the identified "
                             f"{ref.P_mA:.0f} ± {ref.P_mA_sd:.0f}", f)
    return MovementAudit(path, kind, *adm,
                         f"{law}; P within {ref.P_tol_mA:.0f} mA/rad of {ref.P_mA:.0f}", f)


def audit_logs(logs: Sequence[MovementLog], *, delays: Sequence[int] = range(0, 7)) -> Audit:
    """Classify every log by the controller that produced its current (module docstring).

    Parameters
    ----------
    logs : sequence of MovementLog
    delays : sequence of int
        Candidate lags [rows] of the law search
        (:func:`~wristsim.riglogs.sysid.identify_controller`).

    Returns
    -------
    Audit
        Every log's :class:`MovementAudit`, in order; files that cannot be fitted are not
        audited (``controller = None``).
    """
    try:
        ident = identify_controller(logs, 1.0, delays=delays)
    except SysidError:
        return Audit(None, [_classify(lg.path, None, None) for lg in logs])
    law, gmap, d = ident.law, ident.gain_map, ident.delay_samples
    fits = [fit_laws(lg, law, gmap, d) for lg in logs]
    ref = _reference(fits, law, gmap, d)
    return Audit(ref, [_classify(lg.path, f, ref) for lg, f in zip(logs, fits, strict=True)])


def _ranges(values: Sequence[int]) -> str:
    """``[0, 1, 2, 5]`` -> ``"0-2, 5"``."""
    v = sorted(set(values))
    out, start = [], 0
    for k in range(1, len(v) + 1):
        if k == len(v) or v[k] != v[k - 1] + 1:
            out.append(f"{v[start]}" if start == k - 1 else f"{v[start]}-{v[k - 1]}")
            start = k
    return ", ".join(out)


def run_warnings(rows: Sequence[SummaryRow]) -> list[str]:
    """One ``warning:`` line per run (folder of ``rows[i].path``) whose audited movements
    mix controllers, naming the generations (movements, for a fixed-gain session) of each
    class other than ``admittance``."""
    runs: dict[str, list[SummaryRow]] = {}
    for r in rows:
        runs.setdefault(Path(r.path).parent.as_posix(), []).append(r)
    out = []
    for run, mine in sorted(runs.items()):
        decisive = [r for r in mine if r.controller in ("admittance", "pd-only", "other")]
        if len({r.controller for r in decisive}) < 2:
            continue
        parts = []
        for cls in CLASSES:
            got = [r for r in mine if r.controller == cls]
            if not got:
                continue
            text = f"{cls} {len(got)}"
            if cls != "admittance":
                fixed = all(r.mode == "fixed" for r in got)
                nums = [r.individual if fixed else r.generation for r in got]
                nums = [x for x in nums if x is not None]
                if nums:
                    word = "movement" if fixed else "generation"
                    text += f" ({word}{'s' if len(set(nums)) > 1 else ''} {_ranges(nums)})"
            parts.append(text)
        out.append(f"warning: {run or '.'} mixes controllers: " + ", ".join(parts))
    return out


def left_out(controllers: Sequence[str | None], what: str = "movements") -> str:
    """The line saying how many of the ``controllers`` (one per movement) a
    ``--controller admittance`` filter leaves out (those not in :data:`KEPT`), and why."""
    gone = [c for c in controllers if c not in KEPT]
    n_amb = sum(c == "ambiguous" for c in controllers)
    kept = f" ({n_amb} ambiguous kept: a stiff admittance, the identified P)" if n_amb else ""
    if not gone:
        return f"--controller admittance: all {len(controllers)} {what} kept{kept}"
    counts = {c: gone.count(c) for c in ("pd-only", "other", None)}
    why = ", ".join(f"{n} {'not audited' if c is None else c}" for c, n in counts.items() if n)
    return (f"--controller admittance: left out {len(gone)} of {len(controllers)} {what} "
            f"({why}; see `wristsim logs audit`){kept}")
