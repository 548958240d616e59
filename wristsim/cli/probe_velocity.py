"""``wristsim probe --velocity-amplitude V``: passivity with the Coulomb friction in the loop.

Per gain pair, two implementations side by side, both with ideal sensors (no torque noise,
no encoder quantization: the time-domain check models neither):

1. the verdict of :func:`wristsim.friction_passivity.velocity_passivity`: passive for every
   sinusoid of velocity amplitude ``v <= V`` within the stops (the fast sampled-loop version,
   its whole frequency, phase and amplitude grid);
2. the MuJoCo energy probe (:func:`wristsim.sim.probe.probe`) at velocity amplitude ``V`` on
   its own frequencies (those whose motion stays within the stops), each beside the fast
   version's mean power for the motion the probe's handler made, with the friction law
   MuJoCo's ``frictionloss`` amounts to (:func:`wristsim.sim.probe.mujoco_friction_law`,
   eq. (P3)) and with the ideal sign law.
"""

from __future__ import annotations

import numpy as np

from wristsim.config import Config

__all__ = ["velocity_rows", "write_velocity_rows"]

#: Sensors as the time-domain check assumes them.
IDEAL_SENSORS = {"sensor.noise_std": 0.0, "rig.encoder_counts_per_rev": 0}


def _mujoco_config(cfg: Config, V: float, friction: str) -> Config:
    """The probe's config for a friction mode: as is, the equivalent damping at ``V``, or none."""
    from wristsim.friction import coulomb_equivalent_damping

    if friction == "coulomb":
        return cfg
    extra = {"equivalent": float(coulomb_equivalent_damping(cfg.rig.coulomb_friction, V))
             if cfg.rig.coulomb_friction > 0 else 0.0, "off": 0.0}[friction]
    return cfg.with_overrides({"rig.damping": cfg.rig.damping + extra,
                               "rig.coulomb_friction": 0.0})


def velocity_rows(cfg: Config, pairs: list[tuple[float, float]], V: float, friction: str,
                  progress=None) -> list[dict]:
    """One JSON-ready row per gain pair (module docstring); ``V`` [rad/s]."""
    from wristsim.friction import FrictionLaw, sinusoid_power
    from wristsim.friction_passivity import velocity_passivity
    from wristsim.sim.probe import DEFAULT_TICKS_PER_PERIOD, mujoco_friction_law, probe

    cfg = cfg.with_overrides(IDEAL_SENSORS)
    B, K = (np.array(v, dtype=float) for v in zip(*pairs, strict=True))
    verdict = velocity_passivity(cfg, B, K, V, friction)
    mj = _mujoco_config(cfg, V, friction)
    T, q_max = cfg.control.period, cfg.rig.range_of_motion
    ticks = tuple(m for m in DEFAULT_TICKS_PER_PERIOD if V * m * T / (2 * np.pi) <= q_max)
    r = probe(mj, B, K, ticks_per_period=ticks, velocity_amplitude=V, progress=progress)
    m = np.round(2 * np.pi / (r.w * T)).astype(np.int64)
    v, ph = np.abs(r.velocity), np.angle(r.velocity)
    fast = {name: sinusoid_power(mj, B[:, None], K[:, None], v, 1, m, ph,
                                 friction=law).mean_power_w.reshape(r.w.shape)
            for name, law in (("mujoco_law", mujoco_friction_law(mj)),
                              ("coulomb", FrictionLaw.coulomb(mj)))}
    rows = []
    for i in range(B.size):
        rows.append({
            "B": float(B[i]), "K": float(K[i]), "velocity_amplitude": V, "friction": friction,
            "coulomb_friction": cfg.rig.coulomb_friction, "passive": bool(verdict.passive[i]),
            "margin": float(verdict.margin_nm[i]), "n_sinusoids": verdict.n_sinusoids,
            "saturated": bool(verdict.saturated[i]),
            "worst": {"w": float(verdict.w[i]), "v": float(verdict.v[i]),
                      "phase": float(verdict.phase[i]),
                      "mean_power": float(verdict.mean_power_w[i])},
            "probe": [{"w": float(r.w[i, f]), "v": float(v[i, f]),
                       "mean_power_mujoco": float(r.mean_power[i, f]),
                       "mean_power_fast_mujoco_law": float(fast["mujoco_law"][i, f]),
                       "mean_power_fast_coulomb": float(fast["coulomb"][i, f]),
                       "saturated": bool(r.saturated[i, f])} for f in range(r.w.shape[1])]})
    return rows


def write_velocity_rows(rows: list[dict], cfg: Config) -> None:
    """The rows of :func:`velocity_rows` as text."""
    what = {"coulomb": "Coulomb friction {F:g} Nm in the loop (behind the sensor)",
            "equivalent": "the friction's describing-function equivalent b + 4 F_c/(pi v)",
            "off": "no friction"}
    for r in rows:
        print(f"B = {r['B']:g} Nms/rad, K = {r['K']:g} Nm/rad; every sinusoid of velocity "
              f"amplitude <= {r['velocity_amplitude']:g} rad/s within the stops (+-"
              f"{cfg.rig.range_of_motion:g} rad), "
              + what[r["friction"]].format(F=r["coulomb_friction"]) + ":")
        w = r["worst"]
        verdict = "passive" if r["passive"] else "GENERATES energy"
        print(f"  time domain ({r['n_sinusoids']} sinusoids): {verdict}; least P/v "
              f"{r['margin']:.3g} Nm at w = {w['w']:.4g} rad/s, v = {w['v']:.3g} rad/s"
              f"{', drive saturated somewhere' if r['saturated'] else ''}")
        print(f"  MuJoCo probe at v = {r['velocity_amplitude']:g} rad/s, mean power [W] (fast: "
              "the same motion in the time-domain loop):")
        print(f"  {'w [rad/s]':>10} {'v [rad/s]':>10} {'MuJoCo':>11} {'fast, P3 law':>13} "
              f"{'fast, sign':>11}")
        for p in r["probe"]:
            print(f"  {p['w']:>10.4g} {p['v']:>10.3g} {p['mean_power_mujoco']:>11.4g} "
                  f"{p['mean_power_fast_mujoco_law']:>13.4g} "
                  f"{p['mean_power_fast_coulomb']:>11.4g}")
