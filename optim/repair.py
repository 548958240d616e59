"""Algorithm 1's passivity repair: offspring outside the boundary are replaced.

``resample`` (the paper's): a non-passive individual is replaced by a uniform sample of the
box drawn until one is passive (from the algorithm's seeded generator). ``project``: its
``B_y`` is raised, at fixed ``K_y``, to the lowest passive value on a fine grid, then by a
relative margin, keeping the search's information about ``K_y``.
"""

from __future__ import annotations

import json

import numpy as np
from pymoo.core.repair import Repair

from optim.space import GainSpace
from wristsim.config import REPAIRS, Config
from wristsim.errors import InputError
from wristsim.passivity import is_passive, zwidth

__all__ = ["PROJECT_MARGIN", "NoPassivePoint", "PassiveRepair", "check_box_has_passive"]

#: Relative step above the boundary for ``project`` (B -> B_boundary * (1 + margin)).
PROJECT_MARGIN = 0.05
_MAX_DRAWS = 200


class NoPassivePoint(InputError):
    """The search box holds no gains that the criterion calls passive."""


#: Passive fractions already computed, by everything that decides them (a sweep creates
#: hundreds of runs of one config; the sampled criterion costs ~1 s per 64 x 64 grid).
_PASSIVE_FRACTION: dict[tuple, float] = {}


def check_box_has_passive(cfg: Config, criterion: str, n: int = 64) -> float:
    """Fraction of a log grid over the box that is passive; raise if it is zero."""
    o = cfg.optim
    physics = json.dumps({k: v for k, v in cfg.to_dict().items() if k != "optim"},
                         sort_keys=True)
    key = (physics, o.B_min, o.B_max, o.K_min, o.K_max, criterion, n)
    frac = _PASSIVE_FRACTION.get(key)
    if frac is None:
        B = np.logspace(np.log10(o.B_min), np.log10(o.B_max), n)[None, :]
        K = np.logspace(np.log10(o.K_min), np.log10(o.K_max), n)[:, None]
        frac = _PASSIVE_FRACTION[key] = float(np.mean(is_passive(cfg, B, K, criterion)))
    if frac == 0.0:
        raise NoPassivePoint(
            f"no gains in the box B in [{o.B_min:g}, {o.B_max:g}] Nms/rad, K in "
            f"[{o.K_min:g}, {o.K_max:g}] Nm/rad are passive under the '{criterion}' criterion")
    return frac


class PassiveRepair(Repair):
    """Replace or project individuals that ``criterion`` calls non-passive.

    Parameters
    ----------
    cfg : Config
    criterion : str
        ``"paper"``, ``"exact"`` or ``"sampled"``.
    strategy : {"resample", "project"}
    space : GainSpace
    """

    def __init__(self, cfg: Config, criterion: str, strategy: str, space: GainSpace) -> None:
        super().__init__()
        if strategy not in REPAIRS:
            raise ValueError(f"unknown repair strategy {strategy!r}")
        self.cfg, self.criterion, self.strategy, self.space = cfg, criterion, strategy, space

    def passive(self, X: np.ndarray) -> np.ndarray:
        B, K = self.space.decode(X)
        return is_passive(self.cfg, B, K, self.criterion)

    def _do(self, problem, X, random_state=None, **kwargs):
        X = np.array(X, dtype=float, copy=True)
        bad = ~self.passive(X)
        if not bad.any():
            return X
        if self.strategy == "project":
            X, bad = self._project(X, bad)
        # resample (and the few projections that found no passive B_y at their K_y)
        if bad.any():
            if random_state is None:
                raise ValueError("PassiveRepair resamples from the algorithm's generator: "
                                 "pass random_state")
            rng = random_state
            for _ in range(_MAX_DRAWS):
                idx = np.flatnonzero(bad)
                X[idx] = self.space.sample(rng, idx.size)
                bad[idx] = ~self.passive(X[idx])
                if not bad.any():
                    return X
            raise NoPassivePoint(f"resampling found no passive gains in {_MAX_DRAWS} draws")
        return X

    def _project(self, X: np.ndarray, bad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        B, K = self.space.decode(X[bad])
        s = self.space
        region = zwidth(self.cfg, self.criterion, K_values=K, B_range=(s.B_min, s.B_max),
                        n_B=800)
        B_new = region.B_min * (1.0 + PROJECT_MARGIN)
        # no passive B at this K below B_max (or holes in the region): fall back to B_max
        B_new = np.where(np.isfinite(B_new), np.minimum(B_new, s.B_max), s.B_max)
        Xn = X.copy()
        Xn[bad] = s.encode(np.maximum(B, B_new), K)
        return Xn, ~self.passive(Xn)
