"""The search space: Z = [B_y, K_y] inside the configured box, searched in log10 by default."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristsim.config import Config

__all__ = ["GainSpace"]


@dataclass(frozen=True)
class GainSpace:
    """Map between search variables ``X`` (N, 2) and gains ``B`` [Nms/rad], ``K`` [Nm/rad].

    With ``log_scale`` the variables are ``log10 B`` and ``log10 K``: the box spans decades
    and a linear variable would spend almost every sample in the top decade.
    """

    B_min: float
    B_max: float
    K_min: float
    K_max: float
    log_scale: bool

    @classmethod
    def from_config(cls, cfg: Config) -> GainSpace:
        o = cfg.optim
        return cls(o.B_min, o.B_max, o.K_min, o.K_max, o.log_scale)

    @property
    def xl(self) -> NDArray[np.float64]:
        """Lower bounds of the search variables (log10 or linear B [Nms/rad], K [Nm/rad])."""
        return self.encode(self.B_min, self.K_min)[0]

    @property
    def xu(self) -> NDArray[np.float64]:
        """Upper bounds of the search variables."""
        return self.encode(self.B_max, self.K_max)[0]

    def encode(self, B: ArrayLike, K: ArrayLike) -> NDArray[np.float64]:
        """Gains to search variables, shape (N, 2)."""
        BK = np.stack(np.broadcast_arrays(np.atleast_1d(np.asarray(B, dtype=float)),
                                          np.atleast_1d(np.asarray(K, dtype=float))), axis=-1)
        return np.log10(BK) if self.log_scale else BK

    def decode(self, X: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Search variables (N, 2) to ``(B, K)``, clipped into the box."""
        X = np.clip(np.atleast_2d(np.asarray(X, dtype=float)), self.xl, self.xu)
        BK = 10.0**X if self.log_scale else X
        return (np.clip(BK[:, 0], self.B_min, self.B_max),
                np.clip(BK[:, 1], self.K_min, self.K_max))

    def sample(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Uniform samples of the search variables, shape (n, 2)."""
        return self.xl + (self.xu - self.xl) * rng.random((n, 2))
