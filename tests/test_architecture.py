"""The shape of the house (docs/architecture.md), read from the sources with `ast`.

* no import cycle among the project's modules, counting imports inside
  functions too (a function-local import hides a cycle, it does not break it);
* a function-local import is of a heavy third-party module loaded on demand,
  never of a project module;
* the graph loop (`run.graph.run_graphs`, and `run_graph`, its batch of one) has one
  caller in the sources besides the graph itself: `run.runner`, and no study reads a bag back;
* no top-level package holds more than 45 % of the source lines, no module
  more than 450.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = ('road_profile', 'halfcar_plant', 'halfcar_controller', 'halfcar_bags',
            'halfcar_bringup', 'halfcar_gym')
HEAVY = {'matplotlib', 'distributed', 'rosbags', 'foxglove', 'tqdm', 'zstandard', 'lz4', 'zlib_ng',
         'argcomplete', 'yaml', 'importlib', 'control', 'slycot', 'osqp', 'scipy', 'optuna'}
"""Modules that may be imported inside a function: loaded only by the commands that need them
(importlib: ``importlib.metadata`` costs 40 ms of every command; only ``--version`` reads it;
optuna: 0.4 s, only ``halfcar tune``)."""
MAX_MODULE_LINES = 450
MAX_PACKAGE_SHARE = 0.45


def modules() -> dict[str, Path]:
    """Every module of the six packages: dotted name -> file."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((SRC / pkg / pkg).rglob('*.py')):
            parts = path.relative_to(SRC / pkg).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            out[name] = path
    return out


MODULES = modules()


def _package_of(name: str, path: Path) -> str:
    return name if path.name == '__init__.py' else name.rpartition('.')[0]


def imports(name: str):
    """``(imported project module, line, inside a function)`` of every import in `name`;
    third-party ones as ``(None, line, inside, root)``."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(), filename=str(path))
    local = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            local |= {id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = _package_of(name, path).split('.')
                base = base[:len(base) - node.level + 1]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ''
            targets = [f'{mod}.{a.name}' if f'{mod}.{a.name}' in MODULES else mod
                       for a in node.names]
        else:
            continue
        inside = id(node) in local
        for t in targets:
            found = next((t[:i] for i in [len(t)] + [j for j in range(len(t), 0, -1)
                                                     if t[j - 1:j] == '.']
                          if t[:i].rstrip('.') in MODULES), None)
            if found is not None:
                yield found.rstrip('.'), node.lineno, inside, None
            elif t.split('.')[0] not in PACKAGES:
                yield None, node.lineno, inside, t.split('.')[0]


GRAPH = {name: {t for t, _, _, _ in imports(name) if t is not None and t != name}
         for name in MODULES}


def test_the_parser_sees_the_project():
    assert len(MODULES) > 60 and 'halfcar_bringup.run.runner' in MODULES
    assert 'halfcar_bringup.run.graph' in GRAPH['halfcar_bringup.run.runner']
    assert 'halfcar_plant.model' in GRAPH['halfcar_plant.plant']


def test_no_import_cycle():
    """Tarjan's strongly connected components of the import graph: all of size one."""
    index, low, stack, on, cycles = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    assert not cycles, f'import cycles: {cycles}'


def test_function_local_imports_are_heavy_third_party_only():
    local_project, local_other = [], []
    for name in MODULES:
        for target, line, inside, root in imports(name):
            if not inside:
                continue
            if target is not None:
                local_project.append(f'{name}:{line} -> {target}')
            elif root not in HEAVY:
                local_other.append(f'{name}:{line} -> {root}')
    assert not local_project, f'function-local imports of project modules: {local_project}'
    assert not local_other, f'function-local imports of light modules: {local_other}'


def test_the_graph_loop_has_one_caller_and_no_study_reads_back_its_bags():
    callers = []
    for name, path in MODULES.items():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                called = f.id if isinstance(f, ast.Name) else getattr(f, 'attr', None)
                if called in ('run_graph', 'run_graphs') and name != 'halfcar_bringup.run.graph':
                    callers.append(name)
    assert callers == ['halfcar_bringup.run.runner']
    for name in MODULES:
        if name.startswith('halfcar_bringup.studies.'):
            assert 'halfcar_bags.reader' not in GRAPH[name], name


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines())


@pytest.mark.parametrize('name', sorted(MODULES))
def test_no_module_over_450_lines(name):
    assert _lines(MODULES[name]) <= MAX_MODULE_LINES


def test_no_package_holds_most_of_the_house():
    per = {pkg: sum(_lines(p) for n, p in MODULES.items() if n.split('.')[0] == pkg)
           for pkg in PACKAGES}
    total = sum(per.values())
    shares = {pkg: round(n / total, 3) for pkg, n in per.items()}
    assert max(shares.values()) <= MAX_PACKAGE_SHARE, shares
