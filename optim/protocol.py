"""The evaluator protocol: a generation's movements in, one outcome per movement out.

The runner (:mod:`optim.runner`) hands an evaluator the movements still to run and writes
each outcome to the ledger as the evaluator yields it, before asking for the next one. The
simulator's evaluator (:mod:`optim.evaluator`) runs a whole request list as one MuJoCo batch;
the rig's evaluator (``hardware``) runs one real movement per request, with the operator in
the loop. This module imports neither MuJoCo nor Rerun, so that a rig host needs neither.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from wristsim.sim.subjects import Subjects

__all__ = ["EvalOutcome", "EvalRequest", "Evaluator", "scatter_seed"]


@dataclass(frozen=True)
class EvalRequest:
    """One movement to run: whose, which individual, which gains, which noise."""

    run_id: int
    generation: int
    individual: int
    B: float            #: admittance damping B_y [Nms/rad]
    K: float            #: admittance stiffness K_y [Nm/rad]
    seed: tuple[int, ...]  #: per-movement noise seed (run seed, generation, individual)
    subject: Subjects = field(repr=False)
    #: seed of the subject's movement-to-movement scatter (default: ``seed``); the runner adds
    #: the subject's identity, so subjects sharing the noise seeds still scatter independently
    scatter_seed: tuple[int, ...] | None = None


def scatter_seed(seed: tuple[int, ...], subject_seed: int, index: int) -> tuple[int, ...]:
    """The seed of a movement's scatter: its noise seed and the subject's identity (where the
    subject was drawn), so subjects sharing the noise seeds scatter independently."""
    return (*seed, int(subject_seed), int(index))


@dataclass(frozen=True)
class EvalOutcome:
    """Metrics of one movement (``wristsim.sim.task`` definitions) and its time series."""

    request: EvalRequest
    tau_rms: float
    T_total: float
    unstable: bool
    reason: str
    completed: bool
    trace: dict[str, np.ndarray] | None = field(default=None, repr=False)


@runtime_checkable
class Evaluator(Protocol):
    """Runs movements; yields one outcome per request, in any order, as each finishes."""

    def evaluate(self, requests: Sequence[EvalRequest]) -> Iterator[EvalOutcome]: ...
