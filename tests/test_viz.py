"""Rerun logging (wristsim.viz.logger): a recording written, finalized and read back.

Uses ``rerun.chunk.RrdReader`` (rerun-sdk 0.46): ``recordings()`` / ``blueprints()`` list
the stores, ``stream()`` yields ``Chunk`` objects (``entity_path``, ``is_static``,
``timeline_names``, ``to_record_batch()`` with one Arrow column per timeline and per
component, e.g. ``"Scalars:scalars"``, ``"Points2D:positions"``).
"""

from __future__ import annotations

import math
import re
import urllib.request
from collections import defaultdict
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import Chunk, RrdReader

from wristsim import colors
from wristsim.viz.axes import BOX_H, BOX_W, linear_ticks
from wristsim.viz.blueprint import LEGEND, MOVEMENT_SERIES, TIMELINE, VIEWS, blueprint
from wristsim.viz.logger import RerunLogger
from wristsim.viz.server import listening

RUN = "runA"
RUN_B = "runB"                                  # a second run with stiffer gains
K_B = np.array([5.0, 500.0])                    # [Nm/rad]: widens the Z-width frame to 1000
LENGTHS = [[50, 73, 61], [88, 40, 57]]          # samples per movement, 2 generations x 3
UNSTABLE = [[False, True, False], [False, False, True]]
PASSIVE = [[True, True, False], [True, True, True]]


# -- a synthetic run ---------------------------------------------------------------------------
def _trace(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    tr = {"t": np.arange(n) * 2e-3}
    tr.update({k: rng.normal(size=n) for k in MOVEMENT_SERIES})
    tr["extra"] = np.zeros(3)                   # ignored
    return tr


def _gen_arrays(g: int) -> tuple[np.ndarray, ...]:
    B = np.array([0.05, 0.2, 0.8]) * (g + 1)
    K = np.array([2.0, 10.0, 50.0]) / (g + 1)
    tau = np.array([0.3, 0.1, 0.2]) + 0.01 * g
    T = np.array([4.0, 6.0, 5.0]) - 0.5 * g
    return B, K, tau, T, np.array(UNSTABLE[g]), np.array(PASSIVE[g], dtype=int)


def _write_run(viz: RerunLogger) -> dict[int, dict[str, np.ndarray]]:
    viz.log_blueprint()
    K = np.logspace(0, 2, 12)
    B = 0.1 * K**0.5
    B_gap = B.copy()
    B_gap[5] = np.nan                           # splits the "paper" boundary in two
    viz.log_boundaries(RUN, {"paper": (K, B_gap), "exact": (K, 2 * B), "sampled": (K, 3 * B)})
    traces = {}
    for g, lengths in enumerate(LENGTHS):
        for i, n in enumerate(lengths):
            tr = _trace(n, 10 * g + i)
            traces[viz.log_movement(RUN, g, i, tr)] = tr
        viz.log_generation(RUN, g, *_gen_arrays(g), pareto_front=_front(g))
    viz.log_generation(RUN_B, 0, [0.1, 0.2], K_B, [0.2, 0.25], [4.5, 4.0], [False, False],
                       [True, True])
    return traces


def _front(g: int) -> np.ndarray:
    """A front as the caller computes it, in reverse order (the view sorts it by tau_rms)."""
    _, _, tau, T, *_ = _gen_arrays(g)
    return np.column_stack([tau, T])[::-1]


def _chunks(path: Path) -> dict[str, list[Chunk]]:
    out: dict[str, list[Chunk]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        out[chunk.entity_path].append(chunk)
    return out


def _latest(chunks: list[Chunk], column: str, timeline: str = "generation") -> list:
    """The value of ``column`` in the row with the largest ``timeline`` value."""
    rows = []
    for c in chunks:
        rb = c.to_record_batch()
        if column in rb.schema.names:
            rows += zip(rb.column(timeline).to_pylist(), rb.column(column).to_pylist(),
                        strict=True)
    return max(rows, key=lambda r: r[0])[1]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("viz") / "run.rrd"
    with RerunLogger(path, recording_id="test-recording") as viz:
        traces = _write_run(viz)
    assert viz.url is None
    return path, traces


def test_stores(recording):
    path, _ = recording
    reader = RrdReader(path)
    (rec,) = reader.recordings()
    assert (rec.application_id, rec.recording_id) == ("wristsim", "test-recording")
    (bp,) = reader.blueprints()
    views, defaults = {}, {}
    for c in reader.stream(store=bp):
        rb = c.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            (name,) = rb.column("ViewBlueprint:display_name").to_pylist()[-1]
            (cls,) = rb.column("ViewBlueprint:class_identifier").to_pylist()[-1]
            (origin,) = rb.column("ViewBlueprint:space_origin").to_pylist()[-1]
            views[c.entity_path] = (name, cls, origin)
        if "SeriesLines:visible_series" in rb.schema.names:
            defaults[c.entity_path.removesuffix("/defaults")] = tuple(
                rb.column("SeriesLines:visible_series").to_pylist()[-1])
    assert sorted(views.values()) == sorted([
        (VIEWS["zwidth"], "2D", "/zwidth"), (VIEWS["angle"], "TimeSeries", "/movement"),
        (VIEWS["objectives"], "2D", "/objectives"),
        (VIEWS["torque"], "TimeSeries", "/movement"),
        (VIEWS["legend"], "TextDocument", "/legend")])
    shown = {views[p][0]: [s for s, v in zip(MOVEMENT_SERIES, vis, strict=True) if v]
             for p, vis in defaults.items()}
    assert shown == {VIEWS["angle"]: ["q", "target"],
                     VIEWS["torque"]: ["tau_meas", "tau_motor", "tau_human"]}


def test_entities_exist(recording):
    chunks = _chunks(recording[0])
    expected = {f"/movement/{RUN}"}
    expected |= {f"/zwidth/{RUN}/boundary/{c}" for c in ("paper", "exact", "sampled")}
    expected |= {f"/{v}/{RUN}/{e}" for v in ("zwidth", "objectives")
                 for e in ("evaluated", "unstable", "current")}
    expected |= {f"/objectives/{RUN}/pareto", "/legend"}
    expected |= {f"/{v}/axes/{e}" for v in ("zwidth", "objectives")
                 for e in ("grid", "minor_grid", "x_ticks", "y_ticks", "titles")}
    assert expected <= set(chunks)
    (legend,) = chunks["/legend"]
    assert legend.is_static
    assert legend.to_record_batch().column("TextDocument:text").to_pylist() == [[LEGEND]]


def test_movement_samples(recording):
    path, traces = recording
    chunks = _chunks(path)[f"/movement/{RUN}"]
    static = [c for c in chunks if c.is_static]
    assert len(static) == 1
    assert static[0].to_record_batch().column("SeriesLines:names").to_pylist() == [
        list(MOVEMENT_SERIES)]
    rows: dict[int, list] = defaultdict(list)
    gens: dict[int, set[int]] = defaultdict(set)
    n_rows = 0
    for c in chunks:
        if c.is_static:
            continue
        assert set(c.timeline_names) == {"sim_time", "evaluation", "generation"}
        rb = c.to_record_batch()
        n_rows += rb.num_rows
        t_ns = rb.column("sim_time").cast(pa.int64()).to_pylist()
        for ev, g, t, v in zip(rb.column("evaluation").to_pylist(),
                               rb.column("generation").to_pylist(), t_ns,
                               rb.column("Scalars:scalars").to_pylist(), strict=True):
            rows[ev].append((t, v))
            gens[ev].add(g)
    assert n_rows == sum(map(sum, LENGTHS))                    # one row per sample
    assert sorted(rows) == list(range(6))
    for ev, tr in traces.items():
        assert gens[ev] == {ev // 3}
        got = sorted(rows[ev])
        np.testing.assert_array_equal([t for t, _ in got], np.round(tr["t"] * 1e9))
        np.testing.assert_allclose(np.array([v for _, v in got]),   # 5 components per row
                                   np.column_stack([tr[k] for k in MOVEMENT_SERIES]))


def test_boundaries(recording):
    chunks = _chunks(recording[0])
    for name, n_strips in (("paper", 2), ("exact", 1), ("sampled", 1)):
        (c,) = chunks[f"/zwidth/{RUN}/boundary/{name}"]
        assert c.is_static
        (strips,) = c.to_record_batch().column("LineStrips2D:strips").to_pylist()
        assert len(strips) == n_strips
        pts = np.concatenate([np.array(s) for s in strips])
        assert len(pts) == (11 if name == "paper" else 12)
        assert np.isfinite(pts).all()
        np.testing.assert_allclose(pts[0], [0.0, np.log10(0.1 * (1 if name == "paper" else
                                                                    2 if name == "exact" else 3))],
                                   atol=1e-6)


def test_client_boundary_in_the_zwidth_view(tmp_path):
    """``boundary_curves`` of the default rig: every criterion's line, the ``client`` one
    ``B = sqrt(K / c)`` (within one grid step) in its own colour, read back from the file."""
    from wristsim.config import load_config
    from wristsim.passivity import CRITERIA, boundary_curves

    cfg = load_config()
    curves = boundary_curves(cfg, n_B=120)
    path = tmp_path / "client.rrd"
    with RerunLogger(path, recording_id="test-client") as viz:
        viz.log_boundaries(RUN, curves)
    chunks = _chunks(path)
    assert {f"/zwidth/{RUN}/boundary/{c}" for c in CRITERIA} <= set(chunks)
    (c,) = chunks[f"/zwidth/{RUN}/boundary/client"]
    rb = c.to_record_batch()
    assert c.is_static
    (strips,) = rb.column("LineStrips2D:strips").to_pylist()
    (cols,) = rb.column("LineStrips2D:colors").to_pylist()
    (labels,) = rb.column("LineStrips2D:labels").to_pylist()
    assert len(strips) == 1 and labels == ["client"]
    r, g, b = colors.CRITERION_COLORS["client"]
    assert cols == [(r << 24) | (g << 16) | (b << 8) | 0xFF]
    assert colors.CRITERION_COLORS["client"] not in [colors.CRITERION_COLORS[k]
                                                     for k in CRITERIA if k != "client"]
    pts = np.array(strips[0])
    K, B_min = curves["client"]
    np.testing.assert_allclose(pts, np.column_stack([np.log10(K), np.log10(B_min)]), atol=1e-6)
    # the line lies on log10 B = (log10 K - log10 c) / 2, at most one B grid step above it
    # (zwidth's grid: the box widened 10x each way, 120 log-spaced values)
    o = cfg.optim
    step = np.log10(100 * o.B_max / o.B_min) / 119
    above = pts[:, 1] - 0.5 * (pts[:, 0] - np.log10(cfg.passivity.client_c))
    assert above.min() >= -1e-6 and above.max() <= step + 1e-6


def test_zwidth_and_objectives(recording):
    chunks = _chunks(recording[0])
    zw = f"/zwidth/{RUN}"
    evaluated = _latest(chunks[f"{zw}/evaluated"], "Points2D:positions")
    assert len(evaluated) == 6
    B = np.concatenate([_gen_arrays(g)[0] for g in range(2)])
    K = np.concatenate([_gen_arrays(g)[1] for g in range(2)])
    np.testing.assert_allclose(np.array(evaluated), np.column_stack([np.log10(K), np.log10(B)]),
                               rtol=1e-6)
    # at generation 0 the history holds the first generation only
    rows = [(g, p) for c in chunks[f"{zw}/evaluated"]
            for g, p in zip(c.to_record_batch().column("generation").to_pylist(),
                            c.to_record_batch().column("Points2D:positions").to_pylist(),
                            strict=True)]
    assert sorted((g, len(p)) for g, p in rows) == [(0, 3), (1, 6)]
    assert len(_latest(chunks[f"{zw}/unstable"], "Points2D:positions")) == 2
    assert len(_latest(chunks[f"{zw}/current"], "Points2D:positions")) == 3
    colors = _latest(chunks[f"{zw}/evaluated"], "Points2D:colors")
    assert len(set(colors[:3])) == 1 and colors[0] != colors[3]   # coloured by generation

    obj = f"/objectives/{RUN}"
    assert len(_latest(chunks[f"{obj}/evaluated"], "Points2D:positions")) == 6
    front = _front(1)
    front = front[np.argsort(front[:, 0])]
    got = np.array(_latest(chunks[f"{obj}/pareto"], "Points2D:positions"))
    np.testing.assert_allclose(got, front, rtol=1e-6)
    (strip,) = _latest(chunks[f"{obj}/pareto"], "LineStrips2D:strips")
    np.testing.assert_allclose(np.array(strip), front, rtol=1e-6)


# -- sinks -------------------------------------------------------------------------------------
def _port(url: str) -> int:
    return int(urlsplit(url).port)



def test_serve_headless_tee_and_connect(tmp_path):
    path = tmp_path / "served.rrd"
    viz = RerunLogger(path, serve=True, recording_id="served")
    try:
        assert viz.url is not None and viz.grpc_url is not None
        web = urlsplit(viz.url)
        assert (web.scheme, web.hostname) == ("http", "127.0.0.1")
        assert parse_qs(web.query)["url"] == [viz.grpc_url]
        assert viz.grpc_url.startswith("rerun+http://127.0.0.1:")
        assert viz.grpc_url.endswith("/proxy")
        with urllib.request.urlopen(viz.url, timeout=10) as resp:
            assert resp.status == 200
        traces = _write_run(viz)
        viz.recording.flush(timeout_sec=10)     # raises if the gRPC sink is not connected

        # a second logger streaming to the first one's viewer (``connect``)
        other = RerunLogger(connect=viz.grpc_url, recording_id="connected")
        other.log_movement("runB", 0, 0, _trace(20, 1))
        other.recording.flush(timeout_sec=10)
        other.close()
    finally:
        viz.close()
    assert viz.server is not None and viz.server.process.returncode is not None
    assert not listening(_port(viz.url)) and not listening(_port(viz.grpc_url))
    chunks = _chunks(path)                      # the tee'd file is complete
    n = sum(c.num_rows for c in chunks[f"/movement/{RUN}"] if not c.is_static)
    assert n == sum(len(tr["t"]) for tr in traces.values())
    viz.close()                                 # idempotent


def test_disabled_logger_is_noop():
    viz = RerunLogger()
    assert viz.url is None and viz.rrd is None
    viz.log_blueprint()
    assert viz.log_movement(RUN, 0, 0, _trace(5, 0)) == 0
    viz.log_generation(RUN, 0, *_gen_arrays(0))
    viz.close()


def test_bad_inputs():
    viz = RerunLogger()
    tr = _trace(5, 0)
    del tr["tau_human"]
    with pytest.raises(KeyError):
        viz.log_movement(RUN, 0, 0, tr)
    tr = _trace(5, 0)
    tr["q"] = tr["q"][:4]
    with pytest.raises(ValueError):
        viz.log_movement(RUN, 0, 0, tr)
    with pytest.raises(ValueError):
        viz.log_generation(RUN, 0, [1.0], [1.0, 2.0], [1.0], [1.0], [False], [True])
    viz.close()


# -- what a user sees: timeline, axes, frame, hover read-outs ----------------------------------
def _blueprint_column(path: Path, column: str) -> dict[str, list]:
    """Latest value of a component per blueprint entity."""
    reader = RrdReader(path)
    (bp,) = reader.blueprints()
    out = {}
    for c in reader.stream(store=bp):
        rb = c.to_record_batch()
        if column in rb.schema.names:
            out[c.entity_path] = rb.column(column).to_pylist()[-1]
    return out


def _static(chunks: list[Chunk], column: str) -> list:
    """The static value of ``column`` last logged (static data is re-sent as frames grow)."""
    values = [c.to_record_batch().column(column).to_pylist()[-1] for c in chunks
              if c.is_static and column in c.to_record_batch().schema.names]
    assert values, column
    return values[-1]


def test_viewer_opens_on_sim_time(recording):
    # one time panel, on the movements' timeline: per-movement series read as curves there
    assert TIMELINE == "sim_time"
    assert list(_blueprint_column(recording[0], "TimePanelBlueprint:timeline").values()) == [
        ["sim_time"]]
    # the 2D planes are on sim_time too (generation g at g ns: one row per instant), so they
    # show the latest generation on that timeline
    chunks = _chunks(recording[0])
    for entity in (f"/zwidth/{RUN}/evaluated", f"/objectives/{RUN}/pareto"):
        rows = [(t, g) for c in chunks[entity] for t, g in zip(
            c.to_record_batch().column("sim_time").cast(pa.int64()).to_pylist(),
            c.to_record_batch().column("generation").to_pylist(), strict=True)]
        assert sorted(rows) == [(0, 0), (1, 1)]
    for c in chunks[f"/movement/{RUN}"]:
        assert c.is_static or "sim_time" in c.timeline_names


def _ticks(chunks: dict[str, list[Chunk]], plane: str, axis: str) -> tuple[list[str], np.ndarray]:
    labels = _static(chunks[f"/{plane}/axes/{axis}_ticks"], "Points2D:labels")
    pos = np.array(_static(chunks[f"/{plane}/axes/{axis}_ticks"], "Points2D:positions"))
    return labels, pos[:, 0 if axis == "x" else 1]


def test_zwidth_decade_ticks(recording):
    chunks = _chunks(recording[0])
    # data: K 1..100 (boundaries, runA), 500 (runB) -> decades 1..1000;
    # B 0.05..3 (points 0.05..1.6, boundaries 0.1..3) -> decades 0.01..10
    x_labels, x = _ticks(chunks, "zwidth", "x")
    y_labels, y = _ticks(chunks, "zwidth", "y")
    assert x_labels == ["1", "10", "100", "1000"]
    assert y_labels == ["0.01", "0.1", "1", "10"]
    # each label sits at log10 of the value it names
    np.testing.assert_allclose(10.0 ** x, [float(v) for v in x_labels], rtol=1e-6)
    np.testing.assert_allclose(10.0 ** y, [float(v) for v in y_labels], rtol=1e-6)
    # grid: one line per decade of each axis, spanning the frame; minor lines at 2..9 x
    grid = [np.array(s) for s in _static(chunks["/zwidth/axes/grid"], "LineStrips2D:strips")]
    vertical = sorted(float(s[0, 0]) for s in grid if s[0, 0] == s[1, 0])
    np.testing.assert_allclose(vertical, [0, 1, 2, 3], atol=1e-6)
    minor = [np.array(s) for s in _static(chunks["/zwidth/axes/minor_grid"],
                                          "LineStrips2D:strips")]
    minor_x = sorted(float(s[0, 0]) for s in minor if s[0, 0] == s[1, 0])
    np.testing.assert_allclose(minor_x, np.log10([m * 10.0 ** k for k in range(3)
                                                  for m in range(2, 10)]), atol=1e-6)
    titles = _static(chunks["/zwidth/axes/titles"], "Points2D:labels")
    assert any("K [Nm/rad]" in t for t in titles) and any("B [Nms/rad]" in t for t in titles)


def test_objectives_linear_ticks(recording):
    chunks = _chunks(recording[0])
    # tau_rms 0.1..0.31 Nm: range 0.21 / 5 ticks -> step 0.05; T_total 3.5..6 s -> step 0.5
    x_labels, x = _ticks(chunks, "objectives", "x")
    y_labels, y = _ticks(chunks, "objectives", "y")
    assert x_labels == ["0.10", "0.15", "0.20", "0.25", "0.30", "0.35"]
    assert y_labels == ["3.5", "4.0", "4.5", "5.0", "5.5", "6.0"]
    np.testing.assert_allclose(x, [float(v) for v in x_labels], atol=1e-9)
    np.testing.assert_allclose(y, [float(v) for v in y_labels], atol=1e-9)
    titles = _static(chunks["/objectives/axes/titles"], "Points2D:labels")
    assert any("tau_rms [Nm]" in t for t in titles) and any("T_total [s]" in t for t in titles)


def _transform(chunks: list[Chunk]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array(_static(chunks, "Transform3D:translation")),
            np.array(_static(chunks, "Transform3D:scale")))


@pytest.mark.parametrize("plane", ["zwidth", "objectives"])
def test_frame_maps_onto_the_view_box(recording, plane):
    chunks = _chunks(recording[0])
    t, s = _transform(chunks[f"/{plane}/axes"])
    # every run shares the axes' transform, also the run logged before the frame grew
    for run in (RUN, RUN_B):
        t_run, s_run = _transform(chunks[f"/{plane}/{run}"])
        np.testing.assert_array_equal(t_run, t)
        np.testing.assert_array_equal(s_run, s)
    _, x = _ticks(chunks, plane, "x")
    _, y = _ticks(chunks, plane, "y")
    # p_view = translation + scale * p: lower-left tick corner -> (0, 0), upper-right ->
    # (W, -H) (y up: Rerun's 2D views draw +y downwards)
    corners = np.array([[x[0], y[0], 0.0], [x[-1], y[-1], 0.0]])
    np.testing.assert_allclose(t + s * corners, [[0, 0, 0], [BOX_W, -BOX_H, 0]], atol=1e-5)
    # the blueprint's visual bounds hold the whole box
    (bounds,) = [v for v in _blueprint_column(recording[0], "VisualBounds2D:range").values()
                 if v is not None][:1]
    (b,) = bounds
    assert b["x_range"][0] < 0 < BOX_W < b["x_range"][1]
    assert b["y_range"][0] < -BOX_H < 0 < b["y_range"][1]


_LABEL = re.compile(r"gen (\d+): K (\S+) Nm/rad, B (\S+) Nms/rad, tau_rms (\S+) Nm, "
                    r"T_total (\S+) s")


def test_hover_labels_carry_gains_and_objectives(recording):
    chunks = _chunks(recording[0])
    for plane in ("zwidth", "objectives"):
        current = _latest(chunks[f"/{plane}/{RUN}/current"], "Points2D:labels")
        assert current == _latest(chunks[f"/{plane}/{RUN}/evaluated"], "Points2D:labels")[3:]
        labels = _latest(chunks[f"/{plane}/{RUN}/evaluated"], "Points2D:labels")
        assert _latest(chunks[f"/{plane}/{RUN}/evaluated"], "Points2D:show_labels") == [False]
        got = np.array([[float(v) for v in _LABEL.fullmatch(lab).groups()] for lab in labels])
        want = np.concatenate([np.column_stack([np.full(3, g), *(_gen_arrays(g)[i]
                                                                 for i in (1, 0, 2, 3))])
                               for g in range(2)])
        np.testing.assert_allclose(got, want, rtol=5e-3)   # 3 significant digits
    pareto = _latest(chunks[f"/objectives/{RUN}/pareto"], "Points2D:labels")
    front = _front(1)
    front = front[np.argsort(front[:, 0])]
    vals = np.array([[float(v) for v in re.findall(r"[-+0-9.e]+(?= (?:Nm|s))", lab)]
                     for lab in pareto])
    np.testing.assert_allclose(vals, front, rtol=5e-3)


def test_blueprint_of_some_views():
    bp = blueprint(["zwidth"], collapse_panels=True)
    assert bp.collapse_panels
    (view,) = bp.root_container.contents
    assert view.name == VIEWS["zwidth"]
    with pytest.raises(ValueError, match="unknown views"):
        blueprint(["Z-width"])


@pytest.mark.parametrize("seed", range(20))
def test_linear_ticks_cover_with_round_steps(seed):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-100, 100) * 10.0 ** rng.integers(-4, 3)
    hi = lo + rng.uniform(1e-3, 10) * 10.0 ** rng.integers(-3, 3)
    ticks = linear_ticks(lo, hi)
    v = np.array(ticks.major)
    step = np.diff(v)
    assert v[0] <= lo and v[-1] >= hi                       # covers the data
    assert v[1] > lo and v[-2] < hi                         # and no more than one step more
    np.testing.assert_allclose(step, step[0], rtol=1e-6)
    mantissa = step[0] / 10.0 ** math.floor(math.log10(step[0]))
    assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-6
    assert 3 <= len(step) <= 11                             # about 5 steps
    np.testing.assert_allclose([float(s) for s in ticks.labels], v, rtol=0, atol=step[0] / 10)


# -- colours ----------------------------------------------------------------------------------
def test_viridis_samples_are_matplotlibs():
    """The generation colours' table is matplotlib's viridis at 0, 1/4, ..., 1, to 8 bits, and
    the interpolation meets it at those points (first generation purple, last yellow)."""
    import matplotlib

    viridis = matplotlib.colormaps["viridis"]
    x = np.linspace(0.0, 1.0, len(colors.VIRIDIS_SAMPLES))
    expected = np.round(255 * np.array([viridis(v)[:3] for v in x])).astype(int)
    np.testing.assert_array_equal(np.array(colors.VIRIDIS_SAMPLES), expected)
    got = colors.generation_colors(np.arange(5), 4)
    np.testing.assert_array_equal(got, expected)
    # between the samples the five-point table approximates the colormap (its largest
    # deviation, in the green between 1/2 and 3/4, is 27 of 255)
    g = np.arange(101)
    full = 255 * np.array([viridis(v)[:3] for v in g / 100])
    assert np.abs(colors.generation_colors(g, 100) - full).max() < 28
    np.testing.assert_array_equal(colors.generation_colors(np.zeros(3, np.int64), 0),
                                  [expected[-1]] * 3)


def test_named_colours_are_matplotlibs():
    """The tab:* colours of the figures and the Rerun series match matplotlib's."""
    from matplotlib.colors import to_rgb

    def rgb8(name: str) -> tuple[int, ...]:
        return tuple(round(255 * c) for c in to_rgb(name))

    assert colors.CRITERION_COLORS == {"paper": rgb8("tab:blue"), "exact": rgb8("tab:green"),
                                       "sampled": rgb8("tab:red"), "client": rgb8("tab:olive"),
                                       "coupled": rgb8("tab:purple")}
    assert colors.SERIES_COLORS == tuple(rgb8(f"tab:{n}") for n in
                                         ("blue", "gray", "red", "green", "purple"))
    assert colors.BOUNDARY_PALETTE == tuple(rgb8(f"tab:{n}") for n in
                                            ("purple", "brown", "pink", "cyan"))
    assert colors.mpl((255, 0, 51)) == (1.0, 0.0, 0.2)


def test_the_views_define_no_colours_of_their_own():
    """Every colour of the Rerun views comes from wristsim.colors."""
    viz = Path(__file__).resolve().parent.parent / "wristsim" / "viz"
    rgb = re.compile(r"\(\s*\d{1,3}\s*,\s*\d{1,3}\s*,\s*\d{1,3}\s*\)")
    found = [f"{p.name}: {m.group()}" for p in sorted(viz.glob("*.py"))
             for m in rgb.finditer(p.read_text())]
    assert not found, found
