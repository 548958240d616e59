"""``wristsim sysid DIR``: the controller that ran and the plant behind the sensor, from logs."""

from __future__ import annotations

import argparse
import json
import sys

from wristsim.cli.common import check_out_file, config_from_args, prepare_out_file
from wristsim.cli.logs_common import read_folder

__all__ = ["cmd_sysid", "sysid_report"]


def _unique_movements(logs):
    """Drop byte-identical copies (a surviving individual's re-saved file) and non-movements."""
    from wristsim.riglogs.paths import file_digest

    seen, out = set(), []
    for log in logs:
        digest = file_digest(log.path)
        if digest in seen or log.metadata.get("kind", "movement") != "movement":
            continue
        seen.add(digest)
        out.append(log)
    return out


def _ci(pair) -> list[float]:
    return [float(pair[0]), float(pair[1])]


def sysid_report(cfg, logs) -> dict:
    """The ``sysid`` JSON object of a list of (unique) movement logs."""
    from wristsim.riglogs.sysid import identify_controller, identify_plant

    kt, kr = cfg.rig.torque_constant, cfg.rig.gear_ratio
    c = identify_controller(logs, kt, current_limit=cfg.rig.current_limit)
    p = identify_plant(logs, kr, kt)
    import numpy as np

    by_session: dict[str, dict] = {}
    sessions = np.array([lg.metadata.get("session", "") for lg in c.per_file_log])
    for name in sorted(set(sessions.tolist())):
        sel = sessions == name
        by_session[name or "-"] = {
            "n_files": int(sel.sum()), "P_mA": float(np.median(c.per_file_P_mA[sel])),
            "D_mA": float(np.median(c.per_file_D_mA[sel])),
            "r2": float(np.median(c.per_file_r2[sel]))}
    return {
        "inertia_behind_sensor": p.inertia, "inertia_behind_sensor_sd": p.inertia_sd,
        "inertia_behind_sensor_ci": _ci(p.inertia_ci),
        "inertia_behind_sensor_meaning": "inertia behind the flange sensor [kg m^2] (rotor, "
                                         "gearbox, shaft: rig.gear_ratio**2 * "
                                         "rig.rotor_inertia); the handler in front of the "
                                         "sensor does not enter the fit",
        "damping": p.damping, "damping_sd": p.damping_sd, "damping_ci": _ci(p.damping_ci),
        "coulomb_friction": p.coulomb_friction, "coulomb_friction_sd": p.coulomb_friction_sd,
        "coulomb_friction_ci": _ci(p.coulomb_friction_ci), "torque_bias": p.bias,
        "plant_r2": p.r2, "plant_n_files": p.n_files, "plant_n_rows": p.n_rows,
        "kp": c.kp, "kp_sd": c.kp_sd, "kp_ci": [c.P_mA_ci[0] * 1e-3 * kt, c.P_mA_ci[1] * 1e-3 * kt],
        "kd": c.kd, "kd_sd": c.kd_sd, "kd_ci": [c.D_mA_ci[0] * 1e-3 * kt, c.D_mA_ci[1] * 1e-3 * kt],
        "P_mA_per_rad": c.P_mA, "P_mA_per_rad_sd": c.P_mA_sd,
        "D_mA_per_rad_s": c.D_mA, "D_mA_per_rad_s_sd": c.D_mA_sd,
        "P_mA_per_rad_p10_p90": list(c.P_mA_spread), "D_mA_per_rad_s_p10_p90": list(c.D_mA_spread),
        "current_limit": c.current_limit, "n_files_at_current_limit": c.n_files_at_limit,
        "delay_samples": c.delay_samples, "admittance_law": c.law, "gain_map": c.gain_map,
        "controller_r2": c.r2, "controller_n_files": c.n_files,
        "r2_candidates": c.r2_candidates, "current_max_abs": c.current_max_abs,
        "clamp_current": c.clamp_current, "by_session": by_session,
    }


def cmd_sysid(args: argparse.Namespace) -> int:
    """Identify the controller and the plant from the movement logs under DIR."""
    cfg = config_from_args(args)
    fig = check_out_file(args.boundary_figure, (".png",), "--boundary-figure")
    _, logs = read_folder(args.dir, args.skip_bad)
    prepare_out_file(fig, (".png",), "--boundary-figure")
    unique = _unique_movements(logs)
    from wristsim.cli.logs_audit import admittance_only

    unique = admittance_only(unique, args.controller)
    report = sysid_report(cfg, unique)
    if fig is not None:
        import numpy as np

        from wristsim.plots.boundary import plot_boundary_uncertainty

        ident = cfg.with_overrides({
            "rig.rotor_inertia": report["inertia_behind_sensor"] / cfg.rig.gear_ratio**2,
            "rig.damping": max(report["damping"], 0.0),
            "rig.coulomb_friction": max(report["coulomb_friction"], 0.0),
            "control.kp": report["kp"], "control.kd": max(report["kd"], 0.0),
            "control.delay_samples": report["delay_samples"]})
        pts = {}
        for mode in ("constrained", "unconstrained"):
            g = [(lg.B_y, lg.K_y) for lg in unique if lg.metadata.get("mode") == mode
                 and lg.B_y is not None]
            if g:
                pts[f"{mode} (logged)"] = np.array(g)
        print(f"computing the boundary figure {fig} ...", file=sys.stderr)
        report["passive_share"] = plot_boundary_uncertainty(
            ident, fig, damping_ci=tuple(report["damping_ci"]), points=pts)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    r = report
    print(f"controller ({r['controller_n_files']} files): admittance law {r['admittance_law']}, "
          f"gains {r['gain_map']}, lag {r['delay_samples']} rows, median r2 "
          f"{r['controller_r2']:.4f}")
    P10, P90 = r["P_mA_per_rad_p10_p90"]
    D10, D90 = r["D_mA_per_rad_s_p10_p90"]
    print(f"  P = {r['P_mA_per_rad']:.0f} ± {r['P_mA_per_rad_sd']:.0f} mA/rad (median ± per-file "
          f"sd; files 10..90 % {P10:.0f}..{P90:.0f}) -> control.kp = {r['kp']:.4g} Nm/rad "
          f"(motor side; CI of the median {r['kp_ci'][0]:.4g}..{r['kp_ci'][1]:.4g})")
    print(f"  D = {r['D_mA_per_rad_s']:.1f} ± {r['D_mA_per_rad_s_sd']:.1f} mA/(rad/s) (files "
          f"10..90 % {D10:.1f}..{D90:.1f}) -> control.kd = {r['kd']:.3g} Nms/rad (CI "
          f"{r['kd_ci'][0]:.3g}..{r['kd_ci'][1]:.3g})")
    clamp = "none reached" if r["clamp_current"] is None else f"{r['clamp_current']:.3f} A"
    n_lim, lim = r["n_files_at_current_limit"], r["current_limit"]
    reach = (f"REACHES rig.current_limit = {lim:g} A in {n_lim} files (rows at it left out)"
             if n_lim else f"below rig.current_limit = {lim:g} A")
    print(f"  largest |current| {r['current_max_abs']:.3f} A, {reach}; plateau found: {clamp}")
    print(f"plant behind the sensor ({r['plant_n_files']} files, {r['plant_n_rows']} moving "
          f"rows, median r2 {r['plant_r2']:.3f}):")
    for key, unit in (("inertia_behind_sensor", "kg m^2"), ("damping", "Nms/rad"),
                      ("coulomb_friction", "Nm")):
        print(f"  {key} = {r[key]:.4g} ± {r[key + '_sd']:.2g} {unit} (CI of the median "
              f"{r[key + '_ci'][0]:.4g}..{r[key + '_ci'][1]:.4g})")
    print(f"  torque bias {r['torque_bias']:.4f} Nm")
    for label, share in r.get("passive_share", {}).items():
        print(f"  passive share of the box, {label}: {share:.1%}")
    if len(r["by_session"]) > 1:
        print("by session: " + "; ".join(f"{k}: P {v['P_mA']:.0f} mA/rad, r2 {v['r2']:.3f}"
                                         for k, v in r["by_session"].items()))
    return 0
