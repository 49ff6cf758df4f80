"""The bag package's imports: halfcar_plant only, at module level, no cycle (issue 16)."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / 'src'
BAGS = SRC / 'halfcar_bags' / 'halfcar_bags'
PROJECT = ('road_profile', 'halfcar_plant', 'halfcar_controller', 'halfcar_bags',
           'halfcar_bringup')


def _project_imports(path: Path) -> list[tuple[str, bool]]:
    """(module, at module level) of each project import in `path`."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    top |= {id(c) for n in tree.body if isinstance(n, (ast.If, ast.Try))
            for c in ast.walk(n)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out += [(n, id(node) in top) for n in names if n.split('.')[0] in PROJECT]
    return out


def _module(path: Path) -> str:
    return 'halfcar_bags.' + path.stem if path.stem != '__init__' else 'halfcar_bags'


def test_the_bag_package_depends_on_halfcar_plant_only_at_module_level():
    for path in sorted(BAGS.glob('*.py')):
        for name, top in _project_imports(path):
            assert name.split('.')[0] in ('halfcar_bags', 'halfcar_plant'), (path.name, name)
            assert top, f'{path.name}: function-local import of {name}'


def test_the_live_view_imports_project_modules_at_module_level():
    live = SRC / 'halfcar_bringup' / 'halfcar_bringup' / 'report' / 'live.py'
    assert all(top for _, top in _project_imports(live))


def test_frozen_is_data_only_and_there_is_no_cycle():
    modules = {_module(p): p for p in BAGS.glob('*.py')}
    assert _project_imports(modules['halfcar_bags.frozen']) == []
    graph = {m: {n for n, _ in _project_imports(p) if n in modules and n != m}
             for m, p in modules.items()}
    done: set[str] = set()

    def visit(m: str, path: tuple[str, ...]) -> None:
        assert m not in path, 'import cycle: ' + ' -> '.join(path[path.index(m):] + (m,))
        if m in done:
            return
        for n in graph[m]:
            visit(n, path + (m,))
        done.add(m)

    for m in graph:
        visit(m, ())
