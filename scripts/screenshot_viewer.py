"""Screenshots of the Rerun web viewer as a user sees it, redone from scratch.

Runs a small optimization with the ``wristsim optimize`` command (its recording is what a
user opens), serves that recording with the Rerun web viewer on 127.0.0.1
(:class:`wristsim.viz.server.RerunServer`), loads it in headless Chromium driven by
Playwright, and saves PNGs into ``docs/``:

- ``rerun_viewer.png``: the viewer as it opens (the recording's default blueprint, on the
  ``sim_time`` timeline): angle and torque of every movement, the Z-width and objective
  planes;
- ``rerun_zwidth.png``, ``rerun_objectives.png``, ``rerun_angle.png``, ``rerun_torque.png``:
  each view alone, full window (a one-view blueprint from :func:`wristsim.viz.blueprint.blueprint`
  is sent to the served viewer);
- ``rerun_zwidth_hover.png``: the Z-width view with the mouse on a dot of the last
  generation (found by its green halo) and the viewer's read-out of its gains.

Needs Debian's ``chromium`` (``apt-get install chromium``) and the ``viewer`` extra
(``pip install -e ".[viewer]"``: Playwright; do not run ``playwright install``, the system
browser is used). Not run in CI. The viewer needs 30 s or more to load under the software
rasterizer (each shot waits until the picture stops changing), so a run takes a few
minutes.

Usage::

    python scripts/screenshot_viewer.py [--out docs] [--generations 4] [--pop 8] [--wait 30]
"""

from __future__ import annotations

import argparse
import base64
import io
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rerun as rr
from PIL import Image
from rerun.chunk import RrdReader

from wristsim.colors import PASSIVE
from wristsim.viz.blueprint import TIMELINE, blueprint
from wristsim.viz.server import RerunServer

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
WINDOW = {"width": 1600, "height": 1000}    # [CSS px]
TOP_BAR_PX = 32                             # the viewer's top bar (latency counter) [CSS px]
SINGLE_VIEWS = ("zwidth", "objectives", "angle", "torque")   # keys of wristsim.viz.blueprint.VIEWS


def _optimize(out: Path, generations: int, pop: int) -> Path:
    """Run ``wristsim optimize`` into ``out``; the recording it wrote."""
    exe = shutil.which("wristsim", path=str(Path(sys.executable).parent)) or "wristsim"
    cmd = [exe, "optimize", "--generations", str(generations), "--pop", str(pop),
           "--out", str(out)]
    print("running", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)
    (rrd,) = sorted(out.glob("*.rrd"))
    return rrd


def _send_blueprint(grpc_url: str, recording_id: str, views: list[str] | None,
                    timeline: str = TIMELINE) -> None:
    """Make a blueprint of some of the viewer's views active in every connected viewer.

    The stream carries the served recording's id, so that the viewer keeps showing that
    recording (blueprints go by application id, ``"wristsim"``).
    """
    stream = rr.RecordingStream("wristsim", recording_id=recording_id)
    stream.set_sinks(rr.GrpcSink(grpc_url))
    stream.send_blueprint(blueprint(views, collapse_panels=True, timeline=timeline),
                          make_active=True)
    stream.flush(timeout_sec=10)
    stream.disconnect()


def _capture(page, clip_top_px: int = 0) -> bytes:
    """The page as PNG bytes, through the DevTools protocol, without its top ``clip_top_px``.

    ``page.screenshot`` waits for the page's web fonts, which the viewer's canvas never
    reports as loaded here (a 30 s timeout); ``Page.captureScreenshot`` does not wait.
    """
    params: dict = {"format": "png"}
    if clip_top_px:
        params["clip"] = {"x": 0, "y": clip_top_px, "width": WINDOW["width"],
                          "height": WINDOW["height"] - clip_top_px, "scale": 1}
    cdp = page.context.new_cdp_session(page)
    try:
        return base64.b64decode(cdp.send("Page.captureScreenshot", params)["data"])
    finally:
        cdp.detach()


def _wait_until_still(page, min_s: float, max_s: float, before: bytes,
                      period_s: float = 5.0) -> float:
    """Wait until the viewer has drawn everything: two equal frames ``period_s`` apart.

    The viewer ingests a recording progressively (slowly under the software rasterizer);
    its top bar shows a changing latency, so it is left out of the comparison. A frame
    equal to ``before`` (the page before the change waited for: the loading screen, the
    previous layout) does not count as the end.

    Returns
    -------
    float
        Seconds waited [s].
    """
    t0 = time.monotonic()
    time.sleep(min_s)
    last = _capture(page, TOP_BAR_PX)
    while time.monotonic() - t0 < max_s:
        time.sleep(period_s)
        frame = _capture(page, TOP_BAR_PX)
        if frame == last != before:
            break
        last = frame
    else:
        print(f"warning: the viewer still changes after {max_s:.0f} s", file=sys.stderr)
    return time.monotonic() - t0


def _hover_a_current_point(page, png: bytes) -> tuple[int, int] | None:
    """Move the mouse onto a dot of the current generation (found by its green halo).

    Returns the pixel hovered [CSS px], or None when no halo of the passive colour is seen.
    """
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    halo = (np.abs(rgb - np.array(PASSIVE)).max(axis=-1) < 12)
    halo[:TOP_BAR_PX + 30] = False                      # not the title bar
    rows, cols = np.nonzero(halo)
    if rows.size == 0:
        return None
    # the blob around the halo pixel nearest to the picture's centre; its centroid
    centre = np.array(halo.shape) / 2
    i = int(np.argmin((rows - centre[0]) ** 2 + (cols - centre[1]) ** 2))
    near = (rows - rows[i]) ** 2 + (cols - cols[i]) ** 2 < 15 ** 2
    y, x = int(rows[near].mean()), int(cols[near].mean())
    # approach in small steps and wiggle: the viewer redraws (and shows its tooltip) on
    # pointer events only
    page.mouse.move(x - 40, y - 40)
    page.mouse.move(x, y, steps=10)
    for dx in (1, -1) * 3:
        time.sleep(0.5)
        page.mouse.move(x + dx, y)
    return x, y


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parents[1] / "docs",
                        help="folder for the PNGs (default: the repository's docs/)")
    parser.add_argument("--generations", type=int, default=4)
    parser.add_argument("--pop", type=int, default=8)
    parser.add_argument("--wait", type=float, default=30.0,
                        help="seconds for the viewer to load before it is watched for the "
                             "end of its drawing [s]")
    parser.add_argument("--max-wait", type=float, default=400.0,
                        help="seconds after which a shot is taken anyway [s]")
    args = parser.parse_args(argv)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("error: playwright is missing: pip install -e '.[viewer]'", file=sys.stderr)
        return 2
    if not Path(CHROMIUM).is_file():
        print(f"error: no {CHROMIUM}: apt-get install chromium", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        try:
            rrd = _optimize(Path(tmp) / "run", args.generations, args.pop)
        except subprocess.CalledProcessError as err:    # optimize printed its own error line
            print(f"error: wristsim optimize exited with status {err.returncode}",
                  file=sys.stderr)
            return 2
        args.out.mkdir(parents=True, exist_ok=True)
        (recording,) = RrdReader(rrd).recordings()
        with RerunServer(recordings=[rrd]) as server, sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                         args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=WINDOW)
            print("loading", server.url, flush=True)
            page.goto(server.url)
            time.sleep(1.0)
            before = _capture(page, TOP_BAR_PX)             # the loading screen
            shots = {"rerun_viewer.png": None} | {f"rerun_{k}.png": [k] for k in SINGLE_VIEWS}
            for name, views in shots.items():
                if views is not None:
                    _send_blueprint(server.grpc_url, recording.recording_id, views)
                waited = _wait_until_still(page, args.wait if views is None else 5.0,
                                           args.max_wait, before)
                before = _capture(page, TOP_BAR_PX)
                path = args.out / name
                png = _capture(page)
                path.write_bytes(png)
                print(f"wrote {path} (viewer still after {waited:.0f} s)", flush=True)
                if views == ["zwidth"]:                  # a hover read-out of one dot
                    at = _hover_a_current_point(page, png)
                    if at is None:
                        print("warning: no passive halo seen, no hover shot", file=sys.stderr)
                        continue
                    # until the tooltip has faded in (slow under a loaded software rasterizer)
                    _wait_until_still(page, 1.0, args.max_wait, before, period_s=2.0)
                    hover = args.out / "rerun_zwidth_hover.png"
                    hover.write_bytes(_capture(page))
                    page.mouse.move(WINDOW["width"] - 2, WINDOW["height"] - 2)   # off the views
                    before = _capture(page, TOP_BAR_PX)
                    print(f"wrote {hover} (mouse at {at} px)", flush=True)
            browser.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
