"""Algorithm 1's passivity repair: offspring outside the boundary are replaced.

``resample`` (the paper's): a non-passive individual is replaced by a uniform sample of the
box drawn until one is passive (from the algorithm's seeded generator). ``project``: its
``B_y`` is raised, at fixed ``K_y``, to the lowest passive value on a fine grid, then by a
relative margin, keeping the search's information about ``K_y``.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field

import numpy as np
from pymoo.core.repair import Repair

from optim.space import GainSpace
from wristsim.config import REPAIRS, Config
from wristsim.errors import InputError
from wristsim.passivity import gain_grid, is_passive, zwidth

__all__ = ["PROJECT_MARGIN", "NoPassivePoint", "PassiveRepair", "check_box_has_passive"]

#: Relative step above the boundary for ``project`` (B -> B_boundary * (1 + margin)).
PROJECT_MARGIN = 0.05
_MAX_DRAWS = 200


class NoPassivePoint(InputError):
    """The search box holds no gains that the criterion calls passive."""


@dataclass(frozen=True)
class _Box:
    """What decides a box's passive fraction (the key of :func:`_passive_fraction`'s cache):
    every config section but ``optim``, the box's bounds, the criterion and the grid size.
    ``cfg`` rides along outside the key."""

    physics: str
    bounds: tuple[float, float, float, float]
    criterion: str
    n: int
    cfg: Config = field(compare=False, hash=False, repr=False)


@functools.lru_cache(maxsize=64)
def _passive_fraction(box: _Box) -> float:
    B, K = gain_grid(box.cfg, box.n)
    return float(np.mean(is_passive(box.cfg, B[None, :], K[:, None], box.criterion)))


def check_box_has_passive(cfg: Config, criterion: str, n: int = 64) -> float:
    """Fraction of an ``n x n`` log grid over the box that ``criterion`` calls passive; raise
    :class:`NoPassivePoint` if it is zero.

    Computed once per physics, box, criterion and ``n`` (a sweep creates hundreds of runs of
    one config; the sampled criterion costs ~1 s per 64 x 64 grid).

    Parameters
    ----------
    cfg : Config
        The box is ``optim.B_min..B_max`` [Nms/rad] x ``optim.K_min..K_max`` [Nm/rad].
    criterion : str
        ``"paper"``, ``"exact"`` or ``"sampled"``.
    n : int
        Grid points per axis.

    Returns
    -------
    float
        The passive fraction, in (0, 1].
    """
    o = cfg.optim
    physics = json.dumps({k: v for k, v in cfg.to_dict().items() if k != "optim"},
                         sort_keys=True)
    box = _Box(hashlib.sha256(physics.encode()).hexdigest(), (o.B_min, o.B_max, o.K_min, o.K_max),
               criterion, int(n), cfg)
    frac = _passive_fraction(box)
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
