"""The habits that keep the tree in order, held by the test command: ruff (lint and format) and the
import-linter contracts of pyproject.toml (which part may import which)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def run(*argv) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120)


def tool(name: str) -> str:
    path = BIN / name
    if not path.exists():
        pytest.skip(f"{name} is not installed (pip install -e '.[dev]')")
    return str(path)


def test_ruff_finds_nothing():
    r = run(tool("ruff"), "check", "--no-cache", ".")
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_tree_is_ruff_formatted():
    r = run(tool("ruff"), "format", "--check", "--no-cache", ".")
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_import_contracts_hold():
    r = run(tool("lint-imports"), "--no-cache")
    assert r.returncode == 0 and "0 broken" in r.stdout, r.stdout[-3000:] + r.stderr


def test_no_import_circle():
    """A circle (a imports b, b reaches a) is what hides behind a function-level import; none is left."""
    grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter (pip install -e '.[dev]')")
    graph = grimp.build_graph("policy", "turtlebot_sim")
    circles = [
        (a, b)
        for a in sorted(graph.modules)
        for b in sorted(graph.find_modules_directly_imported_by(a))
        if graph.chain_exists(importer=b, imported=a)
    ]
    assert not circles, f"import circles: {circles[:5]}"


def test_every_lazy_import_says_why():
    """An import inside a function is for a heavy or optional module, and a comment beside it (or on
    the line above) says which; the command modules (policy/cli) say it once in their docstrings."""
    import ast

    silent = []
    for path in sorted([*ROOT.glob("policy/**/*.py"), *ROOT.glob("turtlebot_sim/**/*.py")]):
        if path.parent.name == "cli":
            continue
        lines = path.read_text().splitlines()
        for fn in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for node in ast.walk(fn):
                    if isinstance(node, (ast.Import, ast.ImportFrom)):
                        here, above = lines[node.lineno - 1], lines[node.lineno - 2]
                        if "#" not in here and "#" not in above:
                            silent.append(f"{path.relative_to(ROOT)}:{node.lineno}: {here.strip()}")
    assert not silent, "function-level imports without a reason: " + "; ".join(silent)
