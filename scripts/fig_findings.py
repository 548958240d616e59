"""Figure of three findings on the rig's own numbers: ``docs/findings.png``.

Run: ``python scripts/fig_findings.py [--first models/params/presets/first-reading.toml]
[--out docs/findings.png]``.

(a) The rendered static stiffness ``lim_{s->0} s Z(s)`` (eq. Z1 of :mod:`wristsim.continuous`)
against the admittance stiffness ``K_y``: the admittance spring sits in series with the inner
position loop's ``k_r P``, so a ``K_y`` above ``k_r P`` is not rendered.
(b) The share of the optimizer's box (a 40 x 40 log grid) that the ``sampled`` criterion calls
passive, against the physical damping behind the sensor ``rig.damping``: for the project's
first defaults and for the rig as identified from the paper's logs.
(c) For the identified rig, the share of the box (a 12 x 12 log grid) passive for every
sinusoid of velocity amplitude ``v <= V`` within the stops, in the time domain with the Coulomb
friction in the loop (behind the sensor), beside its describing-function equivalent and the
former one-amplitude argument (:func:`wristsim.plots.boundary.velocity_share_curves`; about a
minute).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from wristsim.config import MODELS_DIR, Config, load_config
from wristsim.continuous import impedance
from wristsim.passivity import gain_grid, is_passive
from wristsim.plots.boundary import draw_velocity_shares, velocity_share_curves


def static_stiffness(cfg: Config, K: np.ndarray, B: float) -> np.ndarray:
    """``Re s Z(s)`` at ``s = j 1e-6 rad/s`` [Nm/rad]: the rendered stiffness at rest."""
    s = 1e-6j
    return np.array([(s * complex(impedance(cfg, B, k)[0](s))).real for k in K])


def box_share(cfg: Config, n: int = 40) -> float:
    """Fraction of a log grid over the optimizer's box that ``sampled`` calls passive."""
    B, K = gain_grid(cfg, n)
    return float(is_passive(cfg, B[None, :], K[:, None], "sampled").mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--first", default=str(MODELS_DIR / "params/presets/first-reading.toml"),
                    help="the first-reading rig (the shipped defaults are the identified one)")
    ap.add_argument("--out", default="docs/findings.png")
    args = ap.parse_args()
    rigs = {"first reading (preset)": load_config(args.first),
            "identified (the defaults)": load_config()}
    fig = Figure(figsize=(16, 4.4), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    K = np.logspace(-3, 1, 60)
    b_grid = np.logspace(-4, np.log10(0.1), 40)
    for (label, cfg), color in zip(rigs.items(), ("tab:blue", "tab:red"), strict=True):
        krP = cfg.rig.gear_ratio * cfg.control.kp
        a.loglog(K, static_stiffness(cfg, K, cfg.optim.fixed_B), color=color,
                 label=f"{label}: $k_r P$ = {krP:.3g} Nm/rad")
        a.axhline(krP, color=color, ls=":", lw=1)
        share = [box_share(cfg.with_overrides({"rig.damping": float(x)})) for x in b_grid]
        b.semilogx(b_grid, 100 * np.array(share), color=color, marker="o", ms=3, label=label)
        b.axvline(cfg.rig.damping, color=color, ls="--", lw=1)
        print(f"{label}: k_r P = {krP:.4g} Nm/rad; damping {cfg.rig.damping:g} Nms/rad; "
              f"passive share of the box {100 * box_share(cfg):.1f} %")
    a.loglog(K, K, color="0.5", lw=1, ls="--", label="$K_y$ (a perfect admittance)")
    a.set_xlabel("admittance stiffness $K_y$ [Nm/rad]")
    a.set_ylabel("rendered static stiffness [Nm/rad]")
    a.set_title("(a) $K_y$ in series with the inner loop's $k_r P$", fontsize=10)
    a.legend(fontsize=7)
    a.grid(True, which="both", alpha=0.3)
    b.set_xlabel("damping behind the sensor $b$ [Nms/rad] (dashed: each rig's)")
    b.set_ylabel("sampled-passive share of the rig's search box [%]")
    b.set_title("(b) the sampled boundary is decided by the physical damping", fontsize=10)
    b.legend(fontsize=7)
    b.grid(True, which="both", alpha=0.3)
    identified = rigs["identified (the defaults)"]
    curves = velocity_share_curves(identified)
    draw_velocity_shares(c, curves, f"(c) identified rig: Coulomb friction "
                         f"{identified.rig.coulomb_friction:g} Nm behind the sensor")
    for key in ("coulomb", "equivalent", "former"):
        print(f"identified, {key}: passive share of the box for every v <= V: " + ", ".join(
            f"{v:g} rad/s {100 * sh:.1f} %" for v, sh in zip(curves["V"], curves[key],
                                                               strict=True)))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
