"""No import cycles inside ``synchro_ros``: module-level imports form a DAG."""

import ast
import pathlib
from typing import Dict, List, Set

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / 'synchro_ros'


def _module_name(path: pathlib.Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _top_level_imports(tree: ast.Module) -> List[ast.stmt]:
    """Return the import statements run at import time (not those inside functions)."""
    found, todo = [], list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            for field in ('body', 'orelse', 'finalbody', 'handlers'):
                todo.extend(getattr(node, field, []))
        elif isinstance(node, ast.ExceptHandler):
            todo.extend(node.body)
    return found


def import_graph() -> Dict[str, Set[str]]:
    """Return, per module of the package, the package modules it imports at import time."""
    files = {_module_name(p): p for p in PACKAGE.rglob('*.py')}
    graph: Dict[str, Set[str]] = {}
    for name, path in files.items():
        edges = graph.setdefault(name, set())
        for node in _top_level_imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = node.module or ''
                if node.level:
                    pkg = name if path.name == '__init__.py' else name.rpartition('.')[0]
                    for _ in range(node.level - 1):
                        pkg = pkg.rpartition('.')[0]
                    base = f'{pkg}.{base}' if base else pkg
                subs = [f'{base}.{alias.name}' for alias in node.names]
                targets = [s for s in subs if s in files] or [base]
                if len(targets) < len(subs):
                    targets.append(base)   # names defined in the package itself
            for target in targets:
                # A module's own packages are being imported already: not an edge.
                if target in files and target != name and not name.startswith(target + '.'):
                    edges.add(target)
    return graph


def find_cycle(graph: Dict[str, Set[str]]) -> List[str]:
    """Return one cycle of ``graph`` as a list of modules (empty if there is none)."""
    state: Dict[str, int] = {}   # 1: on the current path, 2: done
    path: List[str] = []

    def visit(node: str) -> List[str]:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                cycle = visit(nxt)
                if cycle:
                    return cycle
        state[node] = 2
        path.pop()
        return []

    for node in sorted(graph):
        if node not in state:
            cycle = visit(node)
            if cycle:
                return cycle
    return []


def test_no_import_cycle_inside_the_package():
    graph = import_graph()
    assert 'synchro_ros.model.dynamics' in graph['synchro_ros.model.stepper']
    cycle = find_cycle(graph)
    assert not cycle, ' -> '.join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set(), 'c': {'a', 'b'}}) == []
