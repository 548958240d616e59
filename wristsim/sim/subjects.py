"""Subjects: per-world human parameters, a struct of arrays with units and admissible ranges.

:class:`Subjects` holds one entry per world of every parameter, checked against the
parameter's physically admissible range; populations draw them
(:func:`wristsim.sim.populations.sample_subjects`). The MuJoCo side of a subject (hand inertia,
grip and wrist impedance, co-contraction impedance, the muscles' torque limit) is written into a
model or a batch by :func:`wristsim.sim.model.set_subject_parameters`; the rest drives the human
motor model (:mod:`wristsim.sim.human`).

References
----------
.. [1] Flash, T., Hogan, N. (1985). The coordination of arm movements: an experimentally
   confirmed mathematical model. J. Neurosci. 5(7), 1688-1703.
.. [2] Harris, C. M., Wolpert, D. M. (1998). Signal-dependent noise determines motor planning.
   Nature 394, 780-784.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wristsim.errors import InputError

__all__ = ["PopulationError", "Subjects", "subjects_table"]


class PopulationError(InputError):
    """A population name, file, distribution or parameter is not allowed."""


def _m(unit: str, lo: float, hi: float, default: float | None = None) -> dict[str, Any]:
    """Metadata of a Subjects field: unit, physically admissible range [lo, hi] and, for an
    optional field, the value it takes when left out."""
    return {"unit": unit, "lo": lo, "hi": hi, "default": default}


@dataclass(frozen=True, eq=False)
class Subjects:
    """Per-world subject parameters, struct of arrays; every field has shape ``(n,)``.

    Angles are at the wrist's flexion/extension axis, positive = flexion (+q).

    Attributes
    ----------
    hand_inertia : ndarray
        Hand inertia about the wrist axis, fingers around the handle [kg m^2].
    wrist_stiffness : ndarray
        Passive (relaxed) wrist stiffness [Nm/rad]; the MuJoCo ``wrist`` joint spring.
    wrist_damping : ndarray
        Passive (relaxed) wrist damping [Nms/rad]; the MuJoCo ``wrist`` joint damper.
    grip_stiffness : ndarray
        Handle-to-hand coupling stiffness (grip, palm soft tissue) [Nm/rad]; ``grip`` joint.
    grip_damping : ndarray
        Handle-to-hand coupling damping [Nms/rad]; ``grip`` joint.
    cocontraction_stiffness : ndarray
        Extra wrist stiffness from co-contraction while moving [Nm/rad], about the planned
        equilibrium; the MuJoCo ``cocontraction`` actuator's gain, scaled by the human model's
        co-contraction level (:mod:`wristsim.sim.human`, eq. (H3)).
    cocontraction_damping : ndarray
        Extra wrist damping from co-contraction while moving [Nms/rad]; likewise.
    reaction_time : ndarray
        Target onset to movement onset [s].
    movement_duration : ndarray
        Planned duration of a minimum-jerk movement of the reference amplitude
        (:data:`wristsim.sim.human.REFERENCE_AMPLITUDE`, 0.8 rad) [s].
    visual_delay : ndarray
        Visuomotor latency before a corrective submovement [s].
    max_torque : ndarray
        Maximum voluntary wrist torque, both directions [Nm]; the MuJoCo ``wrist`` joint's
        ``actuatorfrcrange``.
    noise_coefficient : ndarray
        Signal-dependent motor noise: std of the muscle torque noise divided by the
        magnitude of the commanded torque [-] ([2]_).
    aim_gain : ndarray
        The subject's habitual endpoint as a multiple of the shown target angle [-] (1 = the
        target's centre; a subject who stops early inside the band has < 1).
    aim_scatter : ndarray
        Standard deviation of the endpoint about ``aim_gain * target``, drawn per movement
        [rad] (where inside the band this movement stops).
    reaction_scatter : ndarray
        Standard deviation of the reaction time about ``reaction_time``, drawn per movement
        [s].
    duration_scatter : ndarray
        Standard deviation of the log of the planned duration about ``movement_duration``'s,
        drawn per movement [-] (``exp(duration_scatter)`` is the geometric sd).

    expected_stiffness : ndarray
        Stiffness of the robot the subject's internal model expects, compensated by
        feedforward [Nm/rad] (0 = naive). Not a trait: a session's adaptation
        (:mod:`wristsim.sim.adaptation`) sets it per movement; populations leave it out.

    ``aim_gain`` and the three scatters are the within-subject, movement-to-movement
    variability (:mod:`wristsim.sim.human` draws them at each target); they default to 1, 0, 0, 0
    (no scatter), which is what a population file that does not name them gets.

    ``settled_cocontraction``, ``alarm_speed`` and ``relax_time`` are the impedance adaptation
    of :mod:`wristsim.sim.human` (3b.); they default to 1, 1e3 rad/s and 1 s (full
    co-contraction throughout, as before they existed). ``correction_speed`` makes a visual
    correction wait until the marker has moved slower than it for a visual delay (4.; default
    1e3 rad/s: no wait);
    ``correction_gain`` is the share of the visual error a correction moves by (4.; default 1;
    0.1 to 1.5, above 1 an overshooting subject).
    ``stiffness_compensation`` is the fraction of the handler's felt stiffness the subject's
    feedforward carries (3c.; default 0: the expectation is ``expected_stiffness`` alone),
    ``damping_compensation`` that of its damping at slow speeds (default 0). ``edge_aim``:
    how far short of the band's centre the subject aims, in band half-widths (1b.; default 0).
    ``adaptation_rate_factor``: the subject's learning rate of the handler's stiffness as a
    multiple of ``human.adaptation_rate`` (:mod:`wristsim.sim.adaptation`; default 1: every
    subject learns at the configured rate).

    The movement's targets are not a subject's: the rig's game shows the same targets to
    everyone (``task.target_flexion``, ``task.target_extension``).
    """

    hand_inertia: np.ndarray = field(metadata=_m("kg m^2", 1e-4, 0.1))
    wrist_stiffness: np.ndarray = field(metadata=_m("Nm/rad", 0.0, 100.0))
    wrist_damping: np.ndarray = field(metadata=_m("Nms/rad", 0.0, 10.0))
    grip_stiffness: np.ndarray = field(metadata=_m("Nm/rad", 1e-3, 1e4))
    grip_damping: np.ndarray = field(metadata=_m("Nms/rad", 0.0, 10.0))
    cocontraction_stiffness: np.ndarray = field(metadata=_m("Nm/rad", 0.0, 100.0))
    cocontraction_damping: np.ndarray = field(metadata=_m("Nms/rad", 0.0, 10.0))
    reaction_time: np.ndarray = field(metadata=_m("s", 0.0, 2.0))
    movement_duration: np.ndarray = field(metadata=_m("s", 0.05, 5.0))
    visual_delay: np.ndarray = field(metadata=_m("s", 0.0, 1.0))
    max_torque: np.ndarray = field(metadata=_m("Nm", 1e-3, 100.0))
    noise_coefficient: np.ndarray = field(metadata=_m("-", 0.0, 1.0))
    aim_gain: np.ndarray | None = field(default=None, metadata=_m("-", 0.2, 3.0, 1.0))
    aim_scatter: np.ndarray | None = field(default=None, metadata=_m("rad", 0.0, 0.5, 0.0))
    reaction_scatter: np.ndarray | None = field(default=None, metadata=_m("s", 0.0, 0.5, 0.0))
    duration_scatter: np.ndarray | None = field(default=None, metadata=_m("-", 0.0, 1.5, 0.0))
    expected_stiffness: np.ndarray | None = field(default=None,
                                                  metadata=_m("Nm/rad", 0.0, 100.0, 0.0))
    settled_cocontraction: np.ndarray | None = field(default=None,
                                                     metadata=_m("-", 0.0, 1.0, 1.0))
    alarm_speed: np.ndarray | None = field(default=None, metadata=_m("rad/s", 0.0, 1e3, 1e3))
    relax_time: np.ndarray | None = field(default=None, metadata=_m("s", 1e-3, 60.0, 1.0))
    correction_speed: np.ndarray | None = field(default=None,
                                                metadata=_m("rad/s", 0.0, 1e3, 1e3))
    correction_gain: np.ndarray | None = field(default=None, metadata=_m("-", 0.1, 1.5, 1.0))
    stiffness_compensation: np.ndarray | None = field(default=None,
                                                      metadata=_m("-", 0.0, 1.0, 0.0))
    damping_compensation: np.ndarray | None = field(default=None,
                                                    metadata=_m("-", 0.0, 1.0, 0.0))
    edge_aim: np.ndarray | None = field(default=None, metadata=_m("-", 0.0, 1.0, 0.0))
    adaptation_rate_factor: np.ndarray | None = field(default=None,
                                                      metadata=_m("-", 0.0, 20.0, 1.0))

    def __post_init__(self) -> None:
        n = None
        for f in dataclasses.fields(self):
            raw = getattr(self, f.name)
            if raw is None:  # an optional field left out: its default for every world
                raw = np.full(n, f.metadata["default"])
            value = np.array(raw, dtype=float, ndmin=1)
            if value.ndim != 1:
                raise PopulationError(f"Subjects.{f.name} must be one-dimensional, "
                                      f"got shape {value.shape}")
            if n is None:
                n = value.shape[0]
            elif value.shape[0] != n:
                raise PopulationError(f"Subjects.{f.name} has {value.shape[0]} entries, "
                                      f"expected {n}")
            lo, hi = f.metadata["lo"], f.metadata["hi"]
            bad = ~np.isfinite(value) | (value < lo) | (value > hi)
            if bad.any():
                raise PopulationError(
                    f"Subjects.{f.name} = {value[bad][0]!r}: allowed range is "
                    f"[{lo:g}, {hi:g}] {f.metadata['unit']}")
            value.flags.writeable = False
            object.__setattr__(self, f.name, value)

    def __len__(self) -> int:
        return int(self.hand_inertia.shape[0])

    def take(self, index: int | Sequence[int] | np.ndarray) -> Subjects:
        """The subjects at ``index`` (an int keeps a length-1 :class:`Subjects`)."""
        idx = np.atleast_1d(np.asarray(index))
        return Subjects(**{name: values[idx] for name, values in self.to_dict().items()})

    def reachable_angle(self) -> np.ndarray:
        """Largest angle the subject can hold against its own passive wrist [rad].

        ``max_torque / wrist_stiffness``, with a transparent robot. Parameters are sampled
        independently, so a weak, stiff subject may not reach the task's targets (it then
        cannot finish the task, as some patients cannot).
        """
        with np.errstate(divide="ignore"):
            return self.max_torque / self.wrist_stiffness

    def to_dict(self) -> dict[str, np.ndarray]:
        """Field name to array (read-only views)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @staticmethod
    def field_names() -> tuple[str, ...]:
        """The parameter names, in sampling order."""
        return tuple(f.name for f in dataclasses.fields(Subjects))

    @staticmethod
    def optional_fields() -> dict[str, float]:
        """The fields that may be left out, with the value they then take."""
        return {f.name: f.metadata["default"] for f in dataclasses.fields(Subjects)
                if f.metadata["default"] is not None}

    def has_scatter(self) -> bool:
        """Whether any world has movement-to-movement variability (aim, reaction, duration)."""
        return bool(np.any(self.aim_gain != 1.0) or np.any(self.aim_scatter > 0)
                    or np.any(self.reaction_scatter > 0) or np.any(self.duration_scatter > 0))

    @staticmethod
    def unit(name: str) -> str:
        """The unit of field ``name``."""
        return {f.name: f.metadata["unit"] for f in dataclasses.fields(Subjects)}[name]



_SHORT = {
    "hand_inertia": ("J_hand", 1e3, "g m^2"),
    "wrist_stiffness": ("k_wrist", 1.0, None),
    "wrist_damping": ("b_wrist", 1.0, None),
    "grip_stiffness": ("k_grip", 1.0, None),
    "grip_damping": ("b_grip", 1.0, None),
    "cocontraction_stiffness": ("k_cc", 1.0, None),
    "cocontraction_damping": ("b_cc", 1.0, None),
    "reaction_time": ("RT", 1.0, None),
    "movement_duration": ("T_move", 1.0, None),
    "visual_delay": ("T_vis", 1.0, None),
    "max_torque": ("tau_max", 1.0, None),
    "noise_coefficient": ("c_noise", 1.0, None),
    "aim_gain": ("aim", 1.0, None),
    "aim_scatter": ("sd_aim", 1.0, None),
    "reaction_scatter": ("sd_RT", 1.0, None),
    "duration_scatter": ("sd_lnT", 1.0, None),
    "expected_stiffness": ("k_exp", 1.0, None),
    "settled_cocontraction": ("g_set", 1.0, None),
    "alarm_speed": ("v_alarm", 1.0, None),
    "relax_time": ("T_relax", 1.0, None),
    "correction_speed": ("v_corr", 1.0, None),
    "correction_gain": ("c_corr", 1.0, None),
    "stiffness_compensation": ("rho_k", 1.0, None),
    "damping_compensation": ("rho_b", 1.0, None),
    "edge_aim": ("e_aim", 1.0, None),
    "adaptation_rate_factor": ("f_b", 1.0, None),
}


def subjects_table(subjects: Subjects) -> str:
    """A fixed-width text table, one row per subject, units in the header."""
    names = Subjects.field_names()
    heads, units, cols = ["#"], [""], [[str(i) for i in range(len(subjects))]]
    for name in names:
        short, factor, unit = _SHORT[name]
        heads.append(short)
        units.append(f"[{unit or Subjects.unit(name)}]")
        cols.append([f"{v * factor:.4g}" for v in getattr(subjects, name)])
    widths = [max(len(h), len(u), *(len(c) for c in col))
              for h, u, col in zip(heads, units, cols, strict=True)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(heads, widths, strict=True)),
             "  ".join(u.rjust(w) for u, w in zip(units, widths, strict=True))]
    for row in zip(*cols, strict=True):
        lines.append("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
    return "\n".join(lines)
