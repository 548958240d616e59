"""The project's layout, checked on its source: imports point down, modules stay small, SQL
lives in the ledger.

Read from the files with :mod:`ast` (every ``import``, at module level or inside a function),
not from what happens to be imported at run time, so that a lazy import cannot hide an upward
dependency. The layers, bottom to top (a module may import its own layer and the ones below):

0. the core of :mod:`wristsim` (``config``, ``errors``, ``noise``, ``tick``, ``control``,
   ``passivity``, ``colors``, ``table1``, the ``models`` data): what a rig host needs, no MuJoCo;
1. ``wristsim.plots`` and ``wristsim.viz``: figures and Rerun views of plain records;
2. ``wristsim.sim``: the MuJoCo simulator;
3. ``wristsim.riglogs``: the analysis of the rig's logs (replays and predicts on the simulator);
4. ``optim``: the optimizer and its ledger;
5. ``optim.paper`` and ``optim.scale``: the paper's protocol, sweeps at scale;
6. ``hardware``: the rig;
7. the command lines (``wristsim.cli`` and ``python -m wristsim``, ``optim.cli``,
   ``optim.scale.cli``, ``hardware.cli``).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("wristsim", "optim", "hardware")
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80

LAYERS: tuple[tuple[int, str], ...] = (   # (layer, module prefix); the longest prefix decides
    (0, "wristsim"),
    (1, "wristsim.plots"), (1, "wristsim.viz"),
    (2, "wristsim.sim"),
    (3, "wristsim.riglogs"),
    (4, "optim"),
    (5, "optim.paper"), (5, "optim.scale"),
    (6, "hardware"),
    (7, "wristsim.cli"), (7, "wristsim.__main__"), (7, "optim.cli"), (7, "optim.scale.cli"),
    (7, "hardware.cli"),
)


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out[".".join(parts)] = path
    return out


def _layer(module: str) -> int:
    best = max((p for _, p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return dict((p, n) for n, p in LAYERS)[best]


def _first_party_imports(path: Path, known: set[str]) -> set[str]:
    """First-party modules imported anywhere in ``path`` (resolved to a known module)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        for name in names:
            if name.split(".")[0] not in PACKAGES:
                continue
            while name and name not in known:       # `from pkg import name`: name may be a symbol
                name = name.rpartition(".")[0]
            if name:
                found.add(name)
    return found


MODULES = _modules()
GRAPH = {m: _first_party_imports(p, set(MODULES)) - {m} for m, p in MODULES.items()}


def test_the_layers_cover_every_module():
    assert "wristsim.sim.movements" in MODULES and "optim.ledger" in MODULES
    for m in MODULES:
        _layer(m)   # raises on a module outside every layer


def test_imports_point_down():
    upward = [f"{m} (layer {_layer(m)}) imports {d} (layer {_layer(d)})"
              for m, deps in GRAPH.items() for d in sorted(deps) if _layer(d) > _layer(m)]
    assert not upward, "\n".join(upward)


def test_no_import_circle():
    """Depth-first search for a cycle in the import graph (any import, lazy ones too)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(GRAPH[m]):
            if d.startswith(m + ".") or m.startswith(d + "."):
                continue        # a package and its own submodules
            if state.get(d) == 1:
                return [*stack[stack.index(d):], d]
            if d not in state and (cycle := visit(d)):
                return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(GRAPH):
        if m not in state and (cycle := visit(m)):
            pytest.fail("import circle: " + " -> ".join(cycle))


def test_wristsim_main_imports_no_command_package():
    """Every command group registers through the ``wristsim.commands`` entry points."""
    assert GRAPH["wristsim.cli.main"], "the layout test lost track of the CLI's imports"
    assert all(_layer(d) == 0 for d in GRAPH["wristsim.cli.main"]), GRAPH["wristsim.cli.main"]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_and_function_size(module):
    path = MODULES[module]
    text = path.read_text()
    n_lines = text.count("\n")
    assert n_lines <= MAX_MODULE_LINES, f"{module}: {n_lines} lines"
    long = [f"{n.name} ({n.end_lineno - n.lineno + 1} lines)"
            for n in ast.walk(ast.parse(text))
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
            and n.end_lineno - n.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long, f"{module}: {', '.join(long)}"


SQL = re.compile(r"\.execute(many|script)?\(|\b(SELECT|INSERT INTO|CREATE TABLE|UPDATE \w+ SET)\b")


def test_sql_only_in_the_ledger():
    outside = [f"{p.relative_to(ROOT)}:{i}"
               for p in [*MODULES.values(), *sorted((ROOT / "scripts").glob("*.py"))]
               if p != ROOT / "optim" / "ledger.py"
               for i, line in enumerate(p.read_text().splitlines(), 1) if SQL.search(line)]
    assert not outside, "SQL outside optim/ledger.py: " + ", ".join(outside)
