"""A non-editable install works: the built wheel carries the models and the plugin commands.

The wheel is built from this tree and unpacked into a folder of its own, which is put first on
``PYTHONPATH`` (the dependencies come from the test's environment); the commands then run from
another folder, so nothing can be found through the repository checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The wheel of this tree, unpacked (what ``pip install .`` puts in site-packages)."""
    # built from a copy: an in-tree build would leave build/ and *.egg-info in the checkout
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("wristsim", "optim", "hardware", "models"):
        shutil.copytree(ROOT / name, src / name,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    dist = tmp_path_factory.mktemp("dist")
    # the test environment's setuptools (a dev dependency) builds it, as pip would
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                           "--no-build-isolation", "-q", "-w", str(dist), str(src)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    (wheel,) = dist.glob("wristsim-*.whl")
    target = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as z:
        z.extractall(target)
    return target


def _run(target: Path, cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(target)}
    return subprocess.run([sys.executable, "-m", "wristsim", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_wheel_ships_every_model_file(installed):
    shipped = {p.relative_to(installed / "wristsim" / "models").as_posix()
               for p in (installed / "wristsim" / "models").rglob("*") if p.is_file()}
    in_tree = {p.relative_to(ROOT / "models").as_posix() for p in (ROOT / "models").rglob("*")
               if p.is_file() and p.suffix in (".xml", ".toml", ".md", ".py")}
    assert in_tree <= shipped, sorted(in_tree - shipped)


def test_installed_commands_run_from_another_folder(installed, tmp_path):
    where = tmp_path / "elsewhere"
    where.mkdir()
    proc = subprocess.run([sys.executable, "-c", "import wristsim.config as c; "
                           "print(c.MODELS_DIR)"], cwd=where, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(installed)})
    assert Path(proc.stdout.strip()) == installed / "wristsim" / "models", proc.stderr
    p = _run(installed, where, "passivity", "--gains", "0.5", "1", "--json")
    assert p.returncode == 0, p.stderr
    row = json.loads(p.stdout)[0]          # the benchmark is outside the default client bound
    assert row["criterion"] == "client" and row["passive"] is False
    # the optimizer's commands arrive through the installed entry point
    out = where / "a" / "b" / "cmp"
    p = _run(installed, where, "compare", "--subjects", "1", "--generations", "1", "--pop", "2",
             "--out", str(out.relative_to(where)))
    assert p.returncode == 0, p.stderr
    for name in ("table1.md", "table1.csv", "fig5.png", "fig6.png", "recording.rrd",
                 "ledger.sqlite"):
        assert (out / name).stat().st_size > 0, name


def test_the_version_is_stated_once(installed):
    """``pyproject.toml`` reads the version from ``wristsim.__version__`` (no literal of its
    own), and the built wheel carries that version."""
    import tomllib

    import wristsim

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in meta["project"] and "version" in meta["project"]["dynamic"]
    assert meta["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "wristsim.__version__"}
    (dist_info,) = installed.glob("wristsim-*.dist-info")
    assert dist_info.name == f"wristsim-{wristsim.__version__}.dist-info"
    assert f"Version: {wristsim.__version__}" in (dist_info / "METADATA").read_text().splitlines()
    stated = [p.relative_to(ROOT).as_posix() for p in sorted((ROOT / "wristsim").rglob("*.py"))
              if "__version__ =" in p.read_text()]
    assert stated == ["wristsim/__init__.py"]
