"""Per-world random streams: one world's noise never depends on which batch it runs in.

The optimizer evaluates a generation as one batch and must get the same movement for an
individual whether it runs alone, in a batch, or again after a resume. So every world owns
its generators, seeded from its own key (e.g. ``(run seed, generation, individual)``), and
:class:`WorldNoise` serves one draw per world per call, buffered in blocks so the per-tick
cost does not grow with Python calls per world.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["WorldNoise", "world_streams"]

SeedLike = int | Sequence[int] | np.random.SeedSequence


class WorldNoise:
    """Standard normal draws, one independent stream per world.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One per world; world ``i``'s draws come from ``generators[i]`` only.
    block : int
        Draws taken from each generator at a time.
    """

    def __init__(self, generators: Sequence[np.random.Generator], block: int = 256) -> None:
        if any(not isinstance(g, np.random.Generator) for g in generators):
            raise TypeError("WorldNoise needs numpy.random.Generator instances")
        self.generators = list(generators)
        self.block = block
        self._buf = np.empty((len(self.generators), 0))
        self._pos = 0

    @property
    def n(self) -> int:
        return len(self.generators)

    def standard_normal(self, size: int | tuple[int, ...]) -> NDArray[np.float64]:
        """One N(0, 1) draw per world, shape ``(n,)`` (``size`` must equal ``(n,)``)."""
        if np.prod(size) != self.n:
            raise ValueError(f"WorldNoise serves {self.n} worlds, asked for size {size}")
        if self._pos >= self._buf.shape[1]:
            self._buf = np.stack([g.standard_normal(self.block) for g in self.generators])
            self._pos = 0
        out = self._buf[:, self._pos].copy()
        self._pos += 1
        return out.reshape(size)


def world_streams(seeds: Sequence[SeedLike] | np.random.Generator, n: int, streams: int
                  ) -> list[WorldNoise]:
    """``streams`` independent :class:`WorldNoise` sources for ``n`` worlds.

    Parameters
    ----------
    seeds : sequence of seeds (one per world) or numpy.random.Generator
        A seed per world (an int, a tuple of ints such as ``(run_seed, generation,
        individual)``, or a SeedSequence); or a Generator whose ``spawn(n)`` children seed the
        worlds in order (child ``i`` does not depend on ``n``).
    n : int
        Number of worlds.
    streams : int
        Independent streams per world (e.g. sensor noise and motor noise).
    """
    if isinstance(seeds, np.random.Generator):
        per_world = [g.bit_generator.seed_seq for g in seeds.spawn(n)]
    else:
        if len(seeds) != n:
            raise ValueError(f"{len(seeds)} seeds for {n} worlds")
        per_world = [s if isinstance(s, np.random.SeedSequence)
                     else np.random.SeedSequence(s) for s in seeds]
    children = [ss.spawn(streams) for ss in per_world]
    return [WorldNoise([np.random.default_rng(children[i][k]) for i in range(n)])
            for k in range(streams)]
