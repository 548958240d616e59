"""Figs. 5 and 6 as drawn: their axes' labels and titles and what each panel plots.

``compare``'s and ``optimize``'s figures are drawn here from a ledger written by hand (the
runs' movements and traces are made up, so every count is known); the logs' figures are
checked in ``tests/test_logs.py`` and the sweep's in ``tests/test_sweep.py``. The plot
functions return the :class:`matplotlib.figure.Figure` they save, and the checks read it:
axis labels, titles, panel notes, and the number of plotted series (lines, error bars, bands,
scatters).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import FIRST_READING
from matplotlib.collections import PathCollection, PolyCollection
from matplotlib.container import ErrorbarContainer

from optim.ledger import Ledger
from optim.paper.compare import STAGES, records, stage_pairs, table_rows
from optim.paper.report import fig5_from_ledger, fig6_from_rows
from wristsim.config import CRITERIA, load_config
from wristsim.plots.fig5 import Profiles, fig5
from wristsim.plots.fig6 import Curve, Group, Panel, fig6
from wristsim.plots.zwidth import B_LABEL, K_LABEL

GENERATIONS, POP, FIXED = 3, 3, 4


def _trace(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    t = np.arange(n) * 0.01
    return {"t": t, "tau_meas": 0.05 * np.sin(t) + 0.01 * rng.standard_normal(n)}


@pytest.fixture(scope="module")
def ledger(tmp_path_factory):
    """Two subjects x (fixed, unconstrained, constrained), every movement with a trace."""
    rng = np.random.default_rng(0)
    path = tmp_path_factory.mktemp("fig") / "ledger.sqlite"
    with Ledger(path) as led:
        for subject in range(2):
            for mode in ("fixed", "unconstrained", "constrained"):
                gens, pop = (1, FIXED) if mode == "fixed" else (GENERATIONS, POP)
                run = led.create_run(mode, "sampled", 1, {"index": subject}, {}, "d", gens, pop)
                for g in range(1, gens + 1):
                    for i in range(pop):
                        led.add_evaluation({
                            "run_id": run, "generation": g, "individual": i,
                            "B": float(10 ** rng.uniform(-3, 0)),
                            "K": float(10 ** rng.uniform(-2, 1)),
                            "passive": mode != "unconstrained" or i > 0, "margin": 0.1,
                            "tau_rms": float(rng.uniform(0.04, 0.08)),
                            "T_total": float(rng.uniform(5, 6)), "unstable": i == 2 and g == 3,
                            "reason": "", "completed": True, "seed": (1, 2)},
                            _trace(rng, 500 + 10 * i))
    with Ledger(path) as led:
        yield led


def _by_ylabel(fig, text: str):
    return next(ax for ax in fig.axes if ax.get_ylabel() == text)


def test_compare_fig5_panels_are_the_stages(ledger):
    movements = records(ledger)
    rows = {r["stage"]: r for r in table_rows(movements)}
    fig = fig5_from_ledger(ledger, {st.label: stage_pairs(st, movements) for st in STAGES})
    assert [ax.get_title() for ax in fig.axes] == [st.label for st in STAGES]
    assert fig.axes[0].get_ylabel() == "measured torque [Nm]"
    for ax in fig.axes:
        assert ax.get_xlabel() == "time [s]"
        assert len(ax.lines) == 1                                     # the mean profile
        assert len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 1
        note = [t.get_text() for t in ax.texts]
        assert note == [f"{rows[ax.get_title()]['movements']} movements"]
    assert rows["No optimization"]["movements"] == 2 * FIXED


def test_optimize_fig5_has_the_first_and_last_generation(ledger, tmp_path):
    path = tmp_path / "f5.png"
    fig = fig5_from_ledger(ledger, {"1st generation": [(2, 1)],
                                    f"generation {GENERATIONS}": [(2, GENERATIONS)]}, path)
    assert path.stat().st_size > 10_000
    assert [ax.get_title() for ax in fig.axes] == ["1st generation", "generation 3"]
    assert [t.get_text() for t in fig.axes[1].texts] == [f"{POP} movements"]


def test_compare_fig6_one_row_per_mode_one_line_per_run(ledger):
    cfg = load_config()
    modes = {m: [ledger.evaluations(r["id"]) for r in ledger.runs() if r["mode"] == m]
             for m in ("unconstrained", "constrained")}
    fig = fig6_from_rows(cfg, modes)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == [f"{m}: {what}" for m in modes for what in (
        "gains per generation", "metrics per generation", "last generation on the Z-width plane")]
    gains = [ax for ax in fig.axes if ax.get_title().endswith("gains per generation")]
    for ax in gains:
        assert ax.get_ylabel() == "$B_y$ [Nms/rad] (o), $K_y$ [Nm/rad] (s)"
        # the gains' axis is the search's: linear on the defaults' linear box
        assert ax.get_xlabel() == "generation" and ax.get_yscale() == (
            "log" if cfg.optim.log_scale else "linear")
        bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
        assert len(bars) == 2 * 2                                    # 2 runs x (B, K)
        assert all(len(b.lines[0].get_xdata()) == GENERATIONS for b in bars)
    metrics = [ax for ax in fig.axes if ax.get_ylabel() == r"$\tau_{rms}$ [Nm] (o, solid)"]
    twins = [ax for ax in fig.axes if ax.get_ylabel() == "$T_{total}$ [s] (s, dashed)"]
    assert len(metrics) == len(twins) == 2
    assert all(len(ax.containers) == 2 for ax in metrics + twins)    # one per run
    for ax in (a for a in fig.axes if a.get_title().endswith("Z-width plane")):
        assert (ax.get_xlabel(), ax.get_ylabel()) == (K_LABEL, B_LABEL)
        assert [ln.get_label() for ln in ax.lines] == [f"{c} boundary" for c in CRITERIA]
        points = [c for c in ax.collections if isinstance(c, PathCollection)]
        assert len(points) == 2 * 2                                  # per run: ok, unstable
        assert sum(len(p.get_offsets()) for p in points) == 2 * POP   # the last generation


def test_fig5_options_per_subject_and_ci(tmp_path):
    t = np.linspace(0, 1, 11)
    tau = np.vstack([np.sin(t) + k for k in range(6)])
    tau[5, 6:] = np.nan                                              # ended early
    p = Profiles(t, tau, ("a", "a", "b", "b", "c", "c"), missing=2)
    fig = fig5({"s": p, "empty": Profiles(t, np.zeros((0, t.size)), (), missing=3)},
               by_subject=True, ylabel="interaction torque [Nm]")
    ax, empty = fig.axes
    assert [ln.get_label() for ln in ax.lines] == ["a (n=2)", "b (n=2)", "c (n=2)"]
    assert [t.get_text() for t in ax.texts] == ["2 of 8 traces missing"]
    assert [t.get_text() for t in empty.texts] == ["no traces; 3 of 3 traces missing"]
    assert ax.get_ylabel() == "interaction torque [Nm]"
    fig = fig5({"s": p}, spread="ci", rng=np.random.default_rng(0), n_boot=50)
    assert [t.get_text() for t in fig.axes[0].texts] == [
        "3 subjects, 95 % CI; 2 of 8 traces missing"]
    with pytest.raises(ValueError, match="random generator"):
        fig5({"s": p}, spread="ci")


def test_fig6_bands_and_panels():
    g = np.arange(1, 4)
    curve = Curve(g, np.ones(3), np.zeros(3), 2 * np.ones(3))
    groups = [Group(name, {"B": curve, "K": curve}) for name in ("x", "y")]
    fig = fig6({"": groups}, [Panel(("B",), "$B_y$ [Nms/rad]", log=True, legend=True),
                              Panel(("K",), "$K_y$ [Nm/rad]")], band=True, title="t")
    a, b = fig.axes
    assert (a.get_ylabel(), b.get_ylabel(), a.get_xlabel()) == (
        "$B_y$ [Nms/rad]", "$K_y$ [Nm/rad]", "generation")
    assert [ln.get_label() for ln in a.lines] == ["x", "y"]
    assert len([c for c in b.collections if isinstance(c, PolyCollection)]) == 2
    assert fig.get_suptitle() == "t"


def _wide_rows(run_id: int, rng: np.random.Generator) -> list[dict]:
    """A run whose gains spread over decades: mean - sd < 0 in every generation."""
    rows = []
    for g in range(1, GENERATIONS + 1):
        for i, b in enumerate((1e-3, 2e-3, 1.0)):
            rows.append({"run_id": run_id, "generation": g, "individual": i, "B": b,
                         "K": 10 * b, "tau_rms": float(rng.uniform(0.04, 0.08)),
                         "T_total": float(rng.uniform(5, 6)), "unstable": i == 1 and g == 3,
                         "passive": True})
    return rows


def test_fig6_legends_by_subject_bars_above_zero_distinct_colours_and_a_title():
    from matplotlib.colors import to_rgb

    rng = np.random.default_rng(1)
    modes = {m: {f"subject {s}": _wide_rows(3 * s + k, rng) for s in range(3)}
             for k, m in enumerate(("unconstrained", "constrained"))}
    # a log-scale search (the first-reading box): sds larger than the mean meet the log axis
    cfg = load_config(FIRST_READING)
    assert cfg.optim.log_scale
    fig = fig6_from_rows(cfg, modes, title="Fig. 6, 3 subjects")
    assert fig.get_suptitle().startswith("Fig. 6, 3 subjects: gains and metrics per generation")
    gains = [ax for ax in fig.axes if ax.get_title().endswith("gains per generation")]
    planes = [ax for ax in fig.axes if ax.get_title().endswith("Z-width plane")]
    assert len(gains) == len(planes) == 2
    run_colours = set()
    for ax in gains:
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels == [f"subject {s}: {k}" for s in range(3) for k in ("B", "K")]
        assert ax.get_yscale() == "log"
        bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
        assert len(bars) == 3 * 2
        for b in bars:
            _, _, (segments,) = b.lines
            ends = np.array([y for seg in segments.get_segments() for _, y in seg])
            assert np.all(ends > 0), ends               # clipped: no bar below zero
            run_colours.add(to_rgb(b.lines[0].get_color()))
        lows = [min(y for seg in b.lines[2][0].get_segments() for _, y in seg) for b in bars
                if b.get_label().endswith(": B")]
        # mean - sd < 0: the bar runs into the panel's bottom edge (it reaches below it)
        assert lows == pytest.approx([ax.get_ylim()[0]] * 3)
    for ax in planes:
        boundary = {ln.get_label(): to_rgb(ln.get_color()) for ln in ax.lines}
        assert list(boundary) == [f"{c} boundary" for c in CRITERIA]
        dots = [c for c in ax.collections if isinstance(c, PathCollection)]
        run_colours |= {tuple(c.get_facecolor()[0][:3]) for c in dots if len(c.get_offsets())}
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert labels == [*boundary, "subject 0", "subject 1", "subject 2",
                          "last generation", "unstable"]
        markers = {h.get_marker() for h in ax.get_legend().legend_handles[-2:]}
        assert markers == {"o", "x"}
        assert not run_colours & set(boundary.values())
    assert len(run_colours) == 3                        # one colour per subject, all rows


def test_zwidth_figure_draws_every_criterion_with_the_client_boundary(tmp_path, monkeypatch):
    """The second panel of the Z-width figure: one line per criterion in its colour, the
    ``client`` one at ``B_y = sqrt(K_y / c)`` (within one grid step), K_y across, B_y up."""
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure

    from wristsim import colors
    from wristsim.passivity import CRITERIA
    from wristsim.plots import zwidth as zw

    drawn: list[Figure] = []

    class Recorded(Figure):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            drawn.append(self)

    monkeypatch.setattr(zw, "Figure", Recorded)
    cfg = load_config()
    out = tmp_path / "z.png"
    _, panel2 = zw.zwidth_figure(cfg, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [c.label for c in panel2] == list(CRITERIA)
    (fig,) = drawn
    ax = fig.axes[1]
    assert (ax.get_xlabel(), ax.get_ylabel()) == (K_LABEL, B_LABEL)
    assert " vs ".join(CRITERIA) in ax.get_title()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert set(CRITERIA) <= set(lines)
    for name in CRITERIA:
        assert to_rgb(lines[name].get_color()) == colors.mpl(colors.CRITERION_COLORS[name])
    K, B = (np.asarray(a, dtype=float) for a in lines["client"].get_data())
    z = panel2[list(CRITERIA).index("client")].region
    B_star = np.sqrt(K / cfg.passivity.client_c)
    assert np.all(B >= B_star * (1 - 1e-12)) and np.all(B <= B_star * z.B_grid[1] / z.B_grid[0])
    assert "client" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_fig6_on_a_linear_box_and_too_many_subjects_to_name():
    """The defaults search a linear box: gains and the Z-width plane on linear axes within
    the box; beyond MAX_LEGEND_GROUPS subjects the legends name none of them (they would
    cover the panels) but every subject keeps its line and its dots."""
    from wristsim.plots.fig6 import MAX_LEGEND_GROUPS

    cfg = load_config()
    assert not cfg.optim.log_scale
    rng = np.random.default_rng(2)
    n = MAX_LEGEND_GROUPS + 2
    modes = {m: {f"subject {s}": _wide_rows(3 * s + k, rng) for s in range(n)}
             for k, m in enumerate(("unconstrained", "constrained"))}
    fig = fig6_from_rows(cfg, modes)
    gains = [ax for ax in fig.axes if ax.get_title().endswith("gains per generation")]
    planes = [ax for ax in fig.axes if ax.get_title().endswith("Z-width plane")]
    o = cfg.optim
    for ax in gains:
        assert ax.get_yscale() == "linear" and ax.get_legend() is None
        assert len([c for c in ax.containers if isinstance(c, ErrorbarContainer)]) == 2 * n
    for ax in planes:
        assert (ax.get_xscale(), ax.get_yscale()) == ("linear", "linear")
        (k0, k1), (b0, b1) = ax.get_xlim(), ax.get_ylim()
        assert k0 <= o.K_min < o.K_max <= k1 and b0 <= o.B_min < o.B_max <= b1
        assert k1 - k0 < 1.2 * (o.K_max - o.K_min)          # the box fills the plane
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert not any(lb.startswith("subject") for lb in labels)
        dots = [c for c in ax.collections if isinstance(c, PathCollection)
                and len(c.get_offsets())]
        assert len(dots) >= n
