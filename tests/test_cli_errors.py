"""Bad input to wristsim's own commands (``wristsim.cli.sim``, ``wristsim.cli.logs``): one
``error:`` line on stderr, exit status 2, nothing written, and the help every option owes.

Each case runs :func:`wristsim.cli.main.main` in this process in an empty working folder and
compares the folder's files before and after; only the closed pipe (``logs summary DIR | head``)
needs a real process. The gains the commands accept (``GAIN_RANGE``) are checked against exact
answers: rational arithmetic for the ``paper`` and ``exact`` criteria, a 50-digit evaluation of
eqs. (S1)-(S2) of :mod:`wristsim.sampled` for the ``sampled`` one.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import warnings
from fractions import Fraction
from pathlib import Path

import mpmath
import pytest
from conftest import FIRST_READING

import wristsim
from wristsim.cli.common import GAIN_RANGE
from wristsim.cli.main import _parser, main
from wristsim.config import load_config
from wristsim.continuous import plant_parameters
from wristsim.passivity import margin
from wristsim.sampled import sampled_frequencies
from wristsim.sim.populations import known_populations

#: Files that are not a TOML file's UTF-8 text, by what they are.
NOT_TOML = {
    "binary": (b"\x89PNG\r\n\x1a\n\xff\xd8\xff\xe0", "not UTF-8 text"),
    "binary with NUL bytes": (bytes(range(256)), "NUL bytes"),
    "UTF-16": ("[rig]\ngear_ratio = 2.0\n".encode("utf-16"), "UTF-16"),
    "UTF-16 without BOM": ("[rig]\ngear_ratio = 2.0\n".encode("utf-16-le"), "NUL bytes"),
    "folder": (None, "is a folder"),
}


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """``wristsim ARGV`` in this process: (exit status, stdout, stderr); an argparse error's
    ``SystemExit`` gives its status."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def files_under(path: Path) -> dict[str, bytes]:
    return {str(p.relative_to(path)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(path.rglob("*"))}


def assert_refused(capsys, folder: Path, argv: list[str], *parts: str) -> str:
    """``argv`` ends in one ``error:`` line naming ``parts``, status 2, ``folder`` unchanged."""
    before = files_under(folder)
    code, out, err = run(capsys, *argv)
    assert code == 2, (argv, err)
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    for part in parts:
        assert part in lines[0], (part, lines[0])
    assert files_under(folder) == before, argv
    return lines[0]


@pytest.fixture
def workdir(tmp_path, monkeypatch) -> Path:
    """An empty working folder with an empty log folder ``empty/`` and the bad files."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    for name, (data, _) in NOT_TOML.items():
        path = tmp_path / (name.replace(" ", "_") + ".toml")
        if data is None:
            path.mkdir()
        else:
            path.write_bytes(data)
    return tmp_path


def _bad(name: str) -> str:
    return name.replace(" ", "_") + ".toml"


# -- --config and --population files that are not TOML text ---------------------------------

CONFIG_COMMANDS = [
    ["passivity", "--gains", "0.5", "1"],
    ["zwidth", "--out", "x/deep/z.png"],
    ["subjects"],
    ["trial", "--gains", "0.5", "1"],
    ["probe", "--gains", "0.5", "1"],
    ["sysid", "empty", "--boundary-figure", "x/deep/b.png"],
    ["replay", "missing.csv", "--out", "x/deep/r.png"],
    ["calibrate", "empty", "--out", "x/deep/p.toml"],
    ["predict", "empty", "--out", "x/deep/p.png"],
]


@pytest.mark.parametrize("kind", list(NOT_TOML))
@pytest.mark.parametrize("argv", CONFIG_COMMANDS, ids=lambda a: a[0])
def test_a_config_that_is_not_toml_text_is_refused(capsys, workdir, argv, kind):
    assert_refused(capsys, workdir, [*argv, "--config", _bad(kind)], "config file",
                   _bad(kind), NOT_TOML[kind][1])


@pytest.mark.parametrize("kind", list(NOT_TOML))
@pytest.mark.parametrize("argv", [
    ["subjects", "--population"],
    ["trial", "--gains", "0.5", "1", "--population"],
    ["predict", "empty", "--out", "x/deep/p.png", "--population"],
    ["calibrate", "empty", "--out", "x/deep/p.toml", "--base"],
], ids=lambda a: a[0])
def test_a_population_file_that_is_not_toml_text_is_refused(capsys, workdir, argv, kind):
    assert_refused(capsys, workdir, [*argv, _bad(kind)], "population file", _bad(kind),
                   NOT_TOML[kind][1])


def test_a_population_file_with_a_word_for_a_number_is_refused(capsys, workdir):
    from wristsim.sim.populations import POPULATIONS_DIR

    text = (POPULATIONS_DIR / "healthy.toml").read_text()
    head, sep, tail = text.partition("median = ")
    assert sep, "healthy.toml has a lognormal with a median"
    (workdir / "words.toml").write_text(head + sep + '"large"' + tail[tail.index("\n"):])
    assert_refused(capsys, workdir, ["subjects", "--population", "words.toml"],
                   "median = 'large'", "finite number")


# -- seeds and finite numbers ----------------------------------------------------------------

@pytest.mark.parametrize("argv", [
    ["subjects", "--seed", "-1"],
    ["trial", "--gains", "0.5", "1", "--seed", "-1"],
    ["trial", "--gains", "0.5", "1", "--subject-seed", "-1"],
    ["probe", "--gains", "0.5", "1", "--seed", "-1"],
    ["zwidth", "--empirical", "--out", "x/deep/z.png", "--seed", "-1"],
    ["calibrate", "empty", "--out", "x/deep/p.toml", "--seed", "-1"],
    ["predict", "empty", "--seed", "-1"],
    ["subjects", "--seed", "1.5"],
], ids=lambda a: "_".join(a[:1] + a[-2:]))
def test_a_negative_or_fractional_seed_is_refused(capsys, workdir, argv):
    assert_refused(capsys, workdir, argv, argv[-2], "seed" if argv[-1] == "-1" else "integer")


@pytest.mark.parametrize(("option", "value"), list(itertools.product(
    ["--torque-bias", "--window"], ["nan", "inf", "-inf", "NaN", "x"])))
def test_replay_refuses_a_non_finite_number(capsys, workdir, option, value):
    assert_refused(capsys, workdir, ["replay", "missing.csv", "--out", "x/r.png",
                                     f"{option}={value}"], option)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "x", "0", "-1", "1e4"])
def test_probe_refuses_a_velocity_amplitude_outside_its_range(capsys, workdir, value):
    """``--velocity-amplitude V``: finite, > 0 and at most ``pi rate_hz q_max`` (440 rad/s: no
    sinusoid of a larger velocity amplitude below the Nyquist frequency stays within the
    stops); the check runs before any work."""
    assert_refused(capsys, workdir, ["probe", "--gains", "0.5", "1",
                                     f"--velocity-amplitude={value}"], "--velocity-amplitude")


def test_probe_refuses_friction_without_a_velocity_amplitude(capsys, workdir):
    assert_refused(capsys, workdir, ["probe", "--gains", "0.5", "1", "--friction", "off"],
                   "--friction needs --velocity-amplitude")


def _wristsim_actions():
    """(command path, action) of every option and positional of wristsim's own commands."""
    parser, handlers = _parser()

    def walk(p, path):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sub in a.choices.items():
                    yield from walk(sub, (*path, name))
            yield path, a

    for path, a in walk(parser, ()):
        if not path or handlers[path[0]].__module__.startswith("wristsim."):
            yield path, a


def test_every_float_option_is_finite_and_every_seed_nonnegative():
    from wristsim.cli.common import finite_float, seed_int

    actions = list(_wristsim_actions())
    assert {p[0] for p, _ in actions if p} >= {"passivity", "logs", "replay", "predict"}
    assert not [(p, a.dest) for p, a in actions if a.type is float]
    seeds = [(p, a) for p, a in actions if "seed" in a.dest]
    assert len(seeds) >= 7 and all(a.type is seed_int for _, a in seeds), seeds
    assert [a.type for p, a in actions if p == ("replay",) and a.dest in
            ("window", "torque_bias")] == [finite_float, finite_float]


# -- nothing is created before every input is checked ---------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["calibrate", "empty", "--out", "x/deep/p.toml"], "no readable *.csv logs"),
    (["calibrate", "missing", "--out", "x/deep/p.toml"], "not a folder"),
    (["calibrate", "empty", "--out", "x/deep/p.toml", "--subjects", "1"], "--subjects"),
    (["calibrate", "empty", "--out", "x/deep/p.toml", "--movements", "1"], "--movements"),
    (["calibrate", "empty", "--out", "x/deep/p.toml", "--base", "martians"], "martians"),
    (["calibrate", "empty", "--out", "x/deep/p.toml", "--benchmark-movements", "7:3"],
     "FIRST <= LAST"),
    (["logs", "table1", "empty", "--out", "x/deep"], "no readable *.csv logs"),
    (["logs", "table1", "empty", "--out", "x/deep", "--benchmark-movements", "a"],
     "FIRST:LAST"),
    (["sysid", "empty", "--boundary-figure", "x/deep/b.png"], "no readable *.csv logs"),
    (["predict", "empty", "--out", "x/deep/p.png"], "no readable *.csv logs"),
    (["predict", "empty", "--out", "x/deep/p.png", "--population", "martians"], "martians"),
    (["replay", "missing.csv", "--out", "x/deep/r.png"], "missing.csv"),
    (["replay", "missing.csv", "--out", "x/deep/r.png", "--window", "0"], "--window"),
    (["zwidth", "--out", "x/deep/z.png", "--set", "rig.damping=-1"], "rig.damping"),
])
def test_no_output_folder_before_every_input_is_checked(capsys, workdir, argv, message):
    assert_refused(capsys, workdir, argv, message)
    assert not (workdir / "x").exists()


def test_predict_refuses_logs_without_gains_before_writing(capsys, workdir):
    folder = workdir / "logs" / "alice-08-set-2021"
    folder.mkdir(parents=True)
    rows = "\n".join(f"{0.01 * k:.6g},0.1,0.01,{5 * k},10" for k in range(20))
    (folder / "movement.csv").write_text("q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]\n"
                                         + rows + "\n")
    assert_refused(capsys, workdir, ["predict", "logs", "--out", "x/deep/p.png"],
                   "no movement log with logged gains")


# -- gains: refused outside GAIN_RANGE, exact within it ---------------------------------------

@pytest.mark.parametrize("gains", [("1e300", "1e-300"), ("1e-300", "1e300"), ("1e7", "1"),
                                   ("1", "1e-7"), ("1e308", "1e308")])
@pytest.mark.parametrize("command", ["passivity", "trial", "probe"])
def test_gains_outside_the_range_are_refused(capsys, workdir, command, gains):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert_refused(capsys, workdir, [command, "--gains", *gains], "--gains",
                       f"[{GAIN_RANGE[0]:g}, {GAIN_RANGE[1]:g}]")


FORMS = list(itertools.product(("spring_damper", "paper"), ("error", "measurement")))


def _overrides(form: str, der: str) -> list[str]:
    return ["--set", f"control.admittance_form={form!r}".replace("'", '"'),
            "--set", f"control.derivative_on={der!r}".replace("'", '"')]


def _rational_passive(cfg, B: float, K: float, criterion: str) -> bool:
    """The ``paper`` or ``exact`` verdict in exact rational arithmetic, eqs. (R1)-(R4) of
    :mod:`wristsim.continuous`: ``min_{x >= 0} R(x) >= 0`` (``inf Re Z`` for a linear ``R``
    with a negative slope is negative)."""
    J, _, b, kr, P, D = map(Fraction, plant_parameters(cfg))
    B, K = Fraction(B), Fraction(K)
    if criterion == "paper":
        return B**2 * D + K * (J * P - D**2 * kr) >= 0
    a, b1, c = _quadratic(cfg, B, K, J, b, kr, P, D)
    if a <= 0:
        return b1 >= 0 and c >= 0
    x = max(-b1 / (2 * a), 0)
    return c + b1 * x + a * x * x >= 0


def _quadratic(cfg, B, K, J, b, kr, P, D):
    """``(a, b_1, c)`` of ``R(x)``, eqs. (R1)-(R4), in the number type of the arguments."""
    beta = b + kr * D
    form, der = cfg.control.admittance_form, cfg.control.derivative_on
    if form == "spring_damper" and der == "error":
        return (0 * B, B * (beta * (B + kr * D) - J * P * kr) + D * J * K * kr,
                B * P**2 * kr**2 + beta * K**2 + b * K * P * kr)
    if form == "spring_damper":
        return (0 * B, B * (B * beta - J * P * kr),
                B * P**2 * kr**2 + beta * K**2 + beta * K * P * kr)
    if der == "error":
        return (B * D * J * kr, B**2 * beta + B * P * b * kr + K * (J * P * kr - D * kr * beta),
                K * (K * beta - P**2 * kr**2))
    return (0 * B, B**2 * beta + B * P * kr * (b + D * kr) + J * K * P * kr,
            K * (K * beta - P**2 * kr**2))


def _pmul(p, q):
    out = [mpmath.mpf(0)] * (len(p) + len(q) - 1)
    for i, x in enumerate(p):
        for j, y in enumerate(q):
            out[i + j] += x * y
    return out


def _mp_sampled_margin(cfg, B: float, K: float) -> mpmath.mpf:
    """``min_w Re Z_T(w)`` of eq. (S2) at 50 digits on the criterion's frequency grid and in
    the limit ``w -> 0`` (``-inf`` when the imposed-motion loop, eq. (S1), is unstable)."""
    mpmath.mp.dps = 50
    J, Jh, b, kr, P, D = (mpmath.mpf(v) for v in plant_parameters(cfg))
    T, d = mpmath.mpf(cfg.control.period), cfg.control.delay_samples
    fc = cfg.sensor.cutoff_hz
    alpha = mpmath.exp(-2 * mpmath.pi * fc * T) if fc > 0 else mpmath.mpf(0)
    B, K = mpmath.mpf(B), mpmath.mpf(K)
    form, der = cfg.control.admittance_form, cfg.control.derivative_on
    A_num = [T / 2, T / 2] if form == "spring_damper" else [mpmath.mpf(1), mpmath.mpf(-1)]
    Cp = [P + D / T, -D / T]
    tau_num = _pmul(_pmul(A_num, [1 - alpha]), Cp if der == "error" else [P])  # in z^-1
    tau_den = _pmul([B + K * T / 2, K * T / 2 - B], [mpmath.mpf(1), -alpha])
    char = [mpmath.mpf(0)] * max(len(tau_den), 1 + d + len(tau_num))
    for i, x in enumerate(tau_den):
        char[i] += x
    for i, x in enumerate(tau_num):
        char[1 + d + i] += kr * x
    roots = mpmath.polyroots(char, maxsteps=500, extraprec=200)
    if max(abs(r) for r in roots) >= 1:
        return mpmath.mpf("-inf")

    def ev(p, zi):
        return sum(c * zi**i for i, c in enumerate(p))

    def z_t(w):
        zi = mpmath.exp(-1j * w * T)
        c_tau = ev(tau_num, zi) / ev(tau_den, zi)
        U = (c_tau * (-J * w**2 + 1j * b * w) - ev(Cp, zi)) / (1 + kr * zi ** (1 + d) * c_tau)
        return (J + Jh) * 1j * w + b - kr * zi**d * (1 - zi) / (1j * w * T) * U / (1j * w)

    grid = [mpmath.mpf(float(w)) for w in sampled_frequencies(cfg)]
    lowest = min(mpmath.re(z_t(w)) for w in grid)
    a, b1, c = _quadratic(cfg, B, K, J, b, kr, P, D)

    def delta2(x):      # |Delta(j w)|^2 at x = w^2, eq. (Z1)
        w = mpmath.sqrt(x)
        h = 1 if form == "spring_damper" else 1j * w
        c_t = kr * (1j * w * D + P) if der == "error" else kr * P
        return abs(1j * w * B + K + c_t * h) ** 2

    lowest = min(lowest, c / delta2(mpmath.mpf(0)))
    if a > 0 and b1 < 0 and mpmath.sqrt(-b1 / (2 * a)) < grid[0]:
        x = -b1 / (2 * a)
        lowest = min(lowest, (c + b1 * x + a * x * x) / delta2(x))
    return lowest


CORNERS = list(itertools.product(GAIN_RANGE, GAIN_RANGE))


@pytest.mark.parametrize(("form", "der"), FORMS)
def test_passivity_at_the_range_corners_is_exact(capsys, form, der):
    """At the four corners of ``GAIN_RANGE``, for every admittance form: no floating-point
    warning, and each criterion's verdict is the exact one (and the sampled margin is the
    50-digit margin to 1e-6)."""
    # the 50-digit reference was derived for the first-reading rig (its preset, explicitly)
    cfg = load_config(FIRST_READING, overrides={"control.admittance_form": form,
                                                "control.derivative_on": der})
    argv = [*(a for B, K in CORNERS for a in ("--gains", repr(B), repr(K))),
            "--config", str(FIRST_READING)]
    for criterion in ("paper", "exact", "sampled"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            code, out, err = run(capsys, "passivity", *argv, *_overrides(form, der),
                                 "--criterion", criterion, "--json")
        assert code == 0 and err == "", err
        rows = json.loads(out)
        assert [(r["B"], r["K"]) for r in rows] == CORNERS
        for r in rows:
            if criterion == "sampled":
                want = _mp_sampled_margin(cfg, r["B"], r["K"])
                got = -math.inf if r["margin"] is None else r["margin"]
                assert r["passive"] == (want >= 0), (r, want)
                if mpmath.isinf(want):
                    assert got == -math.inf, (r, want)
                else:
                    assert abs(got - float(want)) <= 1e-6 * abs(float(want)) + 1e-12, (r, want)
            else:
                assert r["passive"] == _rational_passive(cfg, r["B"], r["K"], criterion), r


@pytest.mark.parametrize(("form", "der"), FORMS)
def test_continuous_verdicts_over_the_whole_range_are_exact(form, der):
    """``paper`` and ``exact`` on a 25 x 25 log grid spanning ``GAIN_RANGE`` agree with the
    rational verdicts, with and without the rig's damping or the inner loop's D."""
    import numpy as np

    g = np.logspace(math.log10(GAIN_RANGE[0]), math.log10(GAIN_RANGE[1]), 25)
    B, K = np.meshgrid(g, g)
    for extra in ({}, {"rig.damping": 0.0}, {"control.kd": 0.0}):
        cfg = load_config(overrides={"control.admittance_form": form,
                                     "control.derivative_on": der, **extra})
        for criterion in ("paper", "exact"):
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                m = margin(cfg, B, K, criterion)
            wrong = [(b, k) for b, k, mi in zip(B.ravel(), K.ravel(), m.ravel(), strict=True)
                     if (mi >= 0) != _rational_passive(cfg, b, k, criterion)]
            assert not wrong, (extra, criterion, wrong[:5])


# -- help, version ---------------------------------------------------------------------------

def test_every_option_and_positional_of_wristsim_commands_has_help():
    """Every action of every wristsim command (``wristsim.cli.sim``, ``wristsim.cli.logs``, the
    program's own) has a help line, every subcommand a summary; ``--population`` and
    ``--base`` list the shipped populations."""
    missing, seen = [], set()
    for path, a in _wristsim_actions():
        seen.add(path[:1])
        if isinstance(a, argparse._SubParsersAction):
            missing += [(path, c.dest) for c in a._choices_actions if not c.help]
        if not a.help or a.help == argparse.SUPPRESS:
            missing.append((path, a.option_strings or a.dest))
        if a.dest in ("population", "base"):
            assert all(name in a.help for name in known_populations()), (path, a.help)
    assert seen >= {(), ("passivity",), ("zwidth",), ("subjects",), ("trial",), ("probe",),
                    ("logs",), ("sysid",), ("replay",), ("calibrate",), ("predict",)}
    assert not missing, missing


def test_every_population_option_lists_the_shipped_populations():
    """Also the ``--population`` of other groups that take it from ``add_subject_options``."""
    parser, _ = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name in ("trial", "optimize", "compare"):
        (a,) = [a for a in sub.choices[name]._actions if a.dest == "population"]
        assert all(p in a.help for p in known_populations()), (name, a.help)


def test_version_and_a_plain_text_top_level_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out == f"wristsim {wristsim.__version__}\n"
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert "README" in text
    for rst in ("``", ":func:", ":mod:", ".. ", "::"):
        assert rst not in text, rst


# -- a closed pipe -----------------------------------------------------------------------------

def test_logs_summary_into_a_pipe_closed_early_exits_quietly(tmp_path):
    """``wristsim logs summary DIR | head -1`` with far more rows than a pipe holds: the
    reader goes away after one line; no traceback, nothing on stderr, status 128 + SIGPIPE
    (as a Unix tool killed by the signal)."""
    folder = tmp_path / "logs" / "alice-08-set-2021"
    folder.mkdir(parents=True)
    rows = "\n".join(f"{0.01 * k:.6g},0.1,{0.02 * math.sin(k):.6g},{5 * k},10"
                     for k in range(20))
    text = "q [rad],qvel [rad/s],tau [Nm],i [mA],dt [ms]\n" + rows + "\n"
    for i in range(1000):              # ~130 bytes a row: 130 kB, twice a pipe's 64 kB
        (folder / f"g{i // 10:03d}_i{i % 10:02d}_K20.00_B30.00.csv").write_text(text)
    script = Path(sys.executable).with_name("wristsim")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.Popen([str(script), "logs", "summary", str(tmp_path / "logs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    first = proc.stdout.readline()
    proc.stdout.close()
    err = proc.stderr.read().decode()
    status = proc.wait(timeout=300)
    proc.stderr.close()
    assert first.startswith(b"path ")
    assert err == "", err
    assert status == 141
