"""The packages' import graph, read from the source (ast): no cycle among module-level imports,
the libraries never import the studio, the app never imports the CLI."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("studio", "recorder", "policy")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            out[name.removesuffix(".__init__")] = f
    return out


def _imports(name: str, path: Path, mods: dict[str, Path], *, top_level: bool) -> set[str]:
    """The project modules `name` imports (at module level only, or anywhere)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level else list(ast.walk(tree))
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = name.split(".")[: len(name.split(".")) - node.level + is_pkg]
                base = ".".join([*parts, *([node.module] if node.module else [])])
            subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in mods]
            targets = subs if len(subs) == len(node.names) else [base, *subs]
        else:
            continue
        for t in targets:
            while t and t not in mods:
                t = t.rpartition(".")[0]
            if t and t != name and not name.startswith(t + "."):  # its own package runs first
                found.add(t)
    return found


def test_no_module_level_import_cycle():
    mods = _modules()
    graph = {m: _imports(m, f, mods, top_level=True) for m, f in mods.items()}
    done: set[str] = set()

    def visit(m: str, path: list[str]) -> None:
        if m in path:
            raise AssertionError("import cycle: " + " -> ".join(path[path.index(m) :] + [m]))
        if m in done:
            return
        for n in sorted(graph[m]):
            visit(n, [*path, m])
        done.add(m)

    for m in sorted(graph):
        visit(m, [])
    assert len(done) > 150


def test_the_libraries_never_import_the_studio_and_the_app_never_the_cli():
    mods = _modules()
    bad = []
    for m, f in mods.items():
        for t in _imports(m, f, mods, top_level=False):
            if m.startswith(("recorder", "policy")) and t.startswith("studio"):
                bad.append(f"{m} -> {t}")
            if m.startswith("studio.app") and t.startswith(("studio.commands", "studio.cli")):
                bad.append(f"{m} -> {t}")
    assert not bad, bad


def test_building_the_cli_loads_no_simulator_model_or_solver():
    """Every `safenight` command, `--help` and a one-line refusal included, parses before any
    of these load: they take seconds to import, and a bad argument must not wait for them."""
    import subprocess
    import sys

    heavy = ("mujoco", "torch", "mink", "trimesh", "numba", "viser", "pinocchio", "ray")
    code = (
        "import sys, studio.cli\n"
        "studio.cli.build_parser()\n"
        f"print(sorted(m for m in {heavy!r} if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "[]"
