"""The ``coupled`` criterion against MuJoCo (wristsim.sim.coupled_check), with the identified
Coulomb friction and without it.

What the criterion claims, and what is asserted here (docs/passivity.md reports the same at a
larger scale, ``scripts/validate_coupled.py``):

- gains it accepts (margin >= 0.001; on the identified rig no gain has a margin above 0.0036,
  so a band of +0.01 would be empty) run 1000 movements of subjects drawn inside the set with
  no linear instability: a movement the task's oscillation rule flags must have a positive
  linear margin with its own subject (a lightly damped mode kept ringing by the motor noise,
  not a growing one), and at most 1 % are flagged;
- without friction, gains it rejects (margin < -0.01) go unstable with its worst human in at
  least 90 % of cases; with the identified friction (0.0325 Nm behind the sensor) they do
  not, nor does a subject outside the set: the friction quenches these small-amplitude
  instabilities, which a linear criterion cannot see (reported, and asserted so that a change
  of it is noticed);
- a subject outside the set (the wrist at 13 Nm/rad and 0.015 Nms/rad) destabilizes accepted
  gains without friction: the set matters.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wristsim.config import load_config
from wristsim.coupled import coupled_verdict
from wristsim.sim.coupled_check import check_gains, subjects_in_set, worst_subjects

PAIRS, SUBJECTS = 20, 50


def _gains(cfg, rng):
    o = cfg.optim
    B, K = rng.uniform(o.B_min, o.B_max, 4000), rng.uniform(o.K_min, o.K_max, 4000)
    m = coupled_verdict(cfg, B, K).margin
    assert m.max() < 0.01                       # why the accepted band is margin >= 0.001
    good, bad = np.flatnonzero(m >= 0.001)[:PAIRS], np.flatnonzero(m < -0.01)[:PAIRS]
    assert good.size == bad.size == PAIRS
    return B[good], K[good], B[bad], K[bad]


def _own_margin(cfg, B, K, s) -> np.ndarray:
    human = np.stack([s.hand_inertia, s.grip_stiffness, s.grip_damping,
                      s.wrist_stiffness + s.cocontraction_stiffness,
                      s.wrist_damping + s.cocontraction_damping], axis=1)
    return np.array([float(coupled_verdict(cfg, b, k, h[None]).margin)
                     for b, k, h in zip(B, K, human, strict=True)])


def _outside(cfg, rng, n):
    s = subjects_in_set(cfg, rng, n)
    return dataclasses.replace(s, wrist_stiffness=np.full(n, 3.0),
                               cocontraction_stiffness=np.full(n, 10.0),
                               wrist_damping=np.full(n, 0.01),
                               cocontraction_damping=np.full(n, 0.005))


@pytest.mark.parametrize("friction", [0.0, None], ids=["no-friction", "identified-friction"])
def test_coupled_in_mujoco(friction):
    cfg = load_config(overrides={} if friction is None else {"rig.coulomb_friction": friction})
    rng = np.random.default_rng(7)
    Bg, Kg, Bb, Kb = _gains(cfg, rng)
    B, K = np.repeat(Bg, SUBJECTS), np.repeat(Kg, SUBJECTS)
    subjects = subjects_in_set(cfg, rng, B.size)
    accepted = check_gains(cfg, B, K, subjects, list(range(B.size)))
    flagged = np.flatnonzero(accepted.unstable)
    assert B.size >= 1000 and flagged.size <= 0.01 * B.size, flagged.size
    assert set(accepted.reason[flagged]) <= {"oscillation"}
    own = _own_margin(cfg, B[flagged], K[flagged], subjects.take(flagged))
    assert np.all(own > 0), own
    rejected = check_gains(cfg, Bb, Kb, worst_subjects(cfg, Bb, Kb, rng), list(range(PAIRS)))
    outside = check_gains(cfg, Bg, Kg, _outside(cfg, rng, PAIRS), list(range(PAIRS)))
    if friction == 0.0:
        assert rejected.unstable_share >= 0.9
        assert outside.unstable_share >= 0.9
    else:
        assert rejected.unstable_share == 0.0 and outside.unstable_share <= 0.1
