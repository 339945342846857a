"""The import contract (docs/design.md §2), checked by scripts/test.sh before the tests.

Two checks over every import statement in visynth, those inside functions included:
  1. import-linter's contracts in pyproject.toml ([tool.importlinter]): the layers, base at the bottom and the
     command at the top, with scenes and imu_synth independent of each other;
  2. no import cycle between files: the strongly connected components of grimp's module graph (import-linter
     installs grimp), each of which is a cycle.

grimp finds a package by walking its folder, and visynth's subpackages live in folders beside visynth/ (setup.py
maps sim/ to visynth.sim), so both checks read a staged copy laid out as the wheel installs it.

Usage: python scripts/contract.py [--root REPO]   (exit 0: kept; 1: broken, with what broke it)
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

import grimp
from importlinter.cli import lint_imports

# Cycles closed by one import inside a function, each left out of the graph: a new cycle, or one closed by another
# import, still fails. Empty: turn a cycle around by moving the code that closes it, not by hiding an import.
KNOWN_CYCLE_IMPORTS: list[tuple[str, str]] = []


def package_folders(root: Path) -> list[str]:
    """setup.py's FOLDERS (each installs as visynth.<folder>), read without running setup()."""
    tree = ast.parse((root / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "FOLDERS" for t in node.targets):
            return list(ast.literal_eval(node.value))
    raise SystemExit(f"contract: {root / 'setup.py'} has no FOLDERS list")


def stage(root: Path, dest: Path) -> None:
    """``dest/visynth`` laid out as installed: visynth/ plus every mapped folder under it, Python files only."""

    def copy(src: Path, to: Path) -> None:
        for path in src.rglob("*.py"):
            if "__pycache__" in path.parts:
                continue
            target = to / path.relative_to(src)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)

    copy(root / "visynth", dest / "visynth")
    for folder in package_folders(root):
        copy(root / folder, dest / "visynth" / folder)


def strongly_connected(graph: grimp.ImportGraph) -> list[set[str]]:
    """Tarjan's components with more than one module (iterative: the graph's depth is not Python's limit)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[set[str]] = []
    for start in sorted(graph.modules):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.find_modules_directly_imported_by(start))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        component.add(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        found.append(component)
    return found


def cycle_path(graph: grimp.ImportGraph, component: set[str]) -> list[str]:
    """One cycle through the component's first module, for the message: a -> b -> ... -> a."""
    first = min(component)
    for nxt in sorted(graph.find_modules_directly_imported_by(first) & component):
        path = graph.find_shortest_chain(importer=nxt, imported=first)
        if path:
            return [first, *path]
    return sorted(component)


def check(root: Path, config: Path) -> int:
    with tempfile.TemporaryDirectory(prefix="visynth-contract.") as tmp:
        stage(root, Path(tmp))
        # lint_imports makes the working folder the first place to import from, so both read the staged copy
        # (before the editable install's hook, which maps the repository's folders).
        with contextlib.chdir(tmp):
            linted = lint_imports(config_filename=str(config), no_cache=True, no_logo=True)
            graph = grimp.build_graph("visynth", cache_dir=None)
    for importer, imported in KNOWN_CYCLE_IMPORTS:
        if graph.direct_import_exists(importer=importer, imported=imported):
            graph.remove_import(importer=importer, imported=imported)
        else:
            print(f"contract: {importer} no longer imports {imported}; take it out of KNOWN_CYCLE_IMPORTS")
    cycles = strongly_connected(graph)
    for component in cycles:
        print(f"contract: import cycle between files: {' -> '.join(cycle_path(graph, component))}")
    if not cycles:
        print(f"contract: no import cycle between files ({len(graph.modules)} modules)")
    return 1 if linted != 0 or cycles else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parent.parent, help="the repository")
    parser.add_argument("--config", type=Path, help="the contracts (default: ROOT/pyproject.toml)")
    args = parser.parse_args(argv)
    root = args.root.resolve()
    return check(root, (args.config or root / "pyproject.toml").resolve())


if __name__ == "__main__":
    os.environ.setdefault("PYTHONDONTWRITEBYTECODE", "1")
    sys.exit(main())
