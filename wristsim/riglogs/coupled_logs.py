"""What the ``coupled`` criterion (:mod:`wristsim.coupled`) says of every logged gain pair.

The logs hold no clear blow-up, so the comparison is one-sided: every logged movement ran to
its end, and a gain pair the criterion rejects while its movement ran stably is a *false
alarm*. A movement counts as *blown up* by the rule of :func:`blew_up`, which a noisy run does
not trip: it compares a movement's high-frequency torque in its last second with its own in
the second before, not with other runs (one shared constrained run carries about ten times the
high-frequency torque of the others throughout), nor with its own start (a subject who grips
harder once moving raises it for good: a step, not a growth).

Blow-up rule, eq. (L1): with ``d_k = tau_k - tau_{k-1}`` (the first difference removes the
slow voluntary torque) and ``R(a, b)`` the RMS of ``d`` over rows with ``a <= t < b``,

    blown up  <=>  max |qvel| > task.velocity_limit
                   or  R(t_end - 1 s, t_end) > GROWTH_RATIO x R(t_end - 2 s, t_end - 1 s).

A loop unstable with ``rho`` per period grows ``rho^100`` per second at 100 Hz: 3x for
``rho - 1 = 0.011``, the margin's scale on the identified rig. A growing oscillation that runs
to the end of the file shows as the second; one cut off by a stop shows as the first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from wristsim.config import Config
from wristsim.coupled import coupled_verdict
from wristsim.riglogs.format import MovementLog
from wristsim.riglogs.stats import SummaryRow

__all__ = ["GROWTH_RATIO", "LoggedPair", "blew_up", "coupled_on_logs", "hf_growth"]

#: The end-to-start ratio of high-frequency torque above which a movement blew up (L1).
GROWTH_RATIO = 3.0
#: The windows of (L1) [s].
WINDOW_S = 1.0


def hf_growth(log: MovementLog) -> float:
    """``R(t_end - 1 s, t_end) / R(t_end - 2 s, t_end - 1 s)`` of eq. (L1) [-]; NaN for a
    file under 2 s."""
    d, t = np.diff(log.tau), log.t[1:]
    ok = np.isfinite(d)
    if t.size == 0 or t[-1] < 2 * WINDOW_S:
        return float("nan")
    end = t[-1]
    first = d[ok & (t >= end - 2 * WINDOW_S) & (t < end - WINDOW_S)]
    last = d[ok & (t >= end - WINDOW_S)]
    if first.size < 2 or last.size < 2:
        return float("nan")
    r0 = float(np.sqrt(np.mean(first**2)))
    return float(np.sqrt(np.mean(last**2))) / r0 if r0 > 0 else float("inf")


def blew_up(cfg: Config, log: MovementLog) -> bool:
    """Eq. (L1)."""
    fast = log.qvel is not None and bool(np.nanmax(np.abs(log.qvel))
                                         > cfg.task.velocity_limit)
    return fast or hf_growth(log) > GROWTH_RATIO


@dataclass(frozen=True)
class LoggedPair:
    """One distinct logged movement: where, which mode, its gains [SI], the criterion's
    margin [-] and worst human, and whether the movement blew up (eq. (L1))."""

    path: str
    subject: str
    mode: str
    B_y: float
    K_y: float
    margin: float
    worst_human: tuple[float, ...]
    hf_growth: float
    blew_up: bool

    @property
    def false_alarm(self) -> bool:
        """Rejected by the criterion, yet it ran without blowing up."""
        return self.margin < 0 and not self.blew_up

    def as_dict(self) -> dict:
        return {**asdict(self), "false_alarm": self.false_alarm}


def coupled_on_logs(cfg: Config, logs: Sequence[MovementLog], rows: Sequence[SummaryRow],
                    keep: Sequence[bool] | None = None) -> list[LoggedPair]:
    """The criterion's verdict on every distinct logged movement with known gains.

    ``rows`` are ``logs``' summary rows (:func:`wristsim.riglogs.stats.summarize`); copies
    (``copy_of``) and non-movements are left out, and so is every movement ``keep`` says no
    to (e.g. the audit's other controllers).
    """
    keep = [True] * len(logs) if keep is None else list(keep)
    chosen = [(lg, r) for lg, r, k in zip(logs, rows, keep, strict=True)
              if k and r.kind == "movement" and r.copy_of is None
              and lg.B_y is not None and lg.K_y is not None and lg.B_y > 0 and lg.K_y > 0]
    if not chosen:
        return []
    B = np.array([lg.B_y for lg, _ in chosen])
    K = np.array([lg.K_y for lg, _ in chosen])
    v = coupled_verdict(cfg, B, K)
    return [LoggedPair(r.path, r.subject, r.mode, float(b), float(k), float(m),
                       tuple(float(x) for x in h), hf_growth(lg), blew_up(cfg, lg))
            for (lg, r), b, k, m, h in zip(chosen, B, K, v.margin, v.worst_human,
                                           strict=True)]
