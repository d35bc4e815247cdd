"""The layering holds: no module imports a layer above its own, the lower layers never reach ROS, no circles.

Every module's source is parsed with ``ast``; every import counts, in-function (lazy) ones included, except
those under ``if TYPE_CHECKING:`` (annotations only: they never run). The layers, lowest first:

    base (conventions, config, errors) < dynamics < soil < hydraulics < sensors < sim < recording
        < ros, msg_conversions < view, top

``msg_conversions`` may import only ROS messages, ``conventions`` and ``errors``; ``view`` is ``excavator view``
(Foxglove, fed by recordings, scenarios or the node); ``top`` is the package's public face and the tools
(``__init__``, ``__main__``, ``cli``, ``bench/``, ``testing``). docs/architecture.md
tables every module with its layer and whether it imports ROS (the README links to it, no copy); the last
test holds the table to the code.
"""
from __future__ import annotations

import ast
import re
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('excavator_dynamics', 'msg_conversions')

RANKS = {'base': 0, 'dynamics': 1, 'soil': 2, 'hydraulics': 3, 'sensors': 4, 'sim': 5, 'recording': 6, 'ros': 7,
         'msg_conversions': 7, 'view': 8, 'top': 8}
TOP = {'excavator_dynamics', 'excavator_dynamics.__main__', 'excavator_dynamics.cli', 'excavator_dynamics.bench',
       'excavator_dynamics.testing'}
TOP_PACKAGES = ('excavator_dynamics.bench',)      # their modules are top too
BASE = {'excavator_dynamics.conventions', 'excavator_dynamics.config', 'excavator_dynamics.errors'}
MSG_CONVERSIONS_MAY_IMPORT = {'excavator_dynamics.conventions', 'excavator_dynamics.errors'}
NO_ROS_LAYERS = ('base', 'dynamics', 'soil', 'hydraulics', 'sensors', 'sim')
ROS_NAMES = {'rclpy', 'rosidl_runtime_py', 'rosidl_parser', 'ament_index_python', 'launch', 'launch_ros',
             'rosbag2_py', 'message_filters', 'tf2_ros'}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


MODULES = {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob('*.py'))}


def layer_of(module: str) -> str:
    if module in TOP or module.rpartition('.')[0] in TOP_PACKAGES:
        return 'top'
    if module in BASE:
        return 'base'
    parts = module.split('.')
    if parts[0] == 'msg_conversions':
        return 'msg_conversions'
    if len(parts) >= 2 and parts[1] in RANKS:      # a module of a layer's folder, or its __init__
        return parts[1]
    raise AssertionError(f'{module}: in no layer; give it one in test/test_layers.py and docs/architecture.md')


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == 'TYPE_CHECKING') or \
           (isinstance(test, ast.Attribute) and test.attr == 'TYPE_CHECKING')


def imports_of(source: str, module: str, is_package: bool, modules: set[str], *,
               type_only: bool = False) -> list[tuple[str, bool]]:
    """(imported name, at load time?) for every import that runs (and with `type_only` those under
    ``if TYPE_CHECKING:`` too); names absolute, ``from p import m`` of a submodule m as ``p.m``. In a module
    that calls ``importlib.import_module``, a string naming a project module counts as an import of it
    (where the string stands)."""
    found: list[tuple[str, bool]] = []
    tree = ast.parse(source)
    dynamic = any(isinstance(n, (ast.Name, ast.Attribute)) and 'import_module' in (getattr(n, 'id', None),
                                                                                  getattr(n, 'attr', None))
                  for n in ast.walk(tree))

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test) and not type_only:
                visit(ast.Module(body=child.orelse, type_ignores=[]), in_function)
                continue
            if dynamic and isinstance(child, ast.Constant) and child.value in modules:
                found.append((child.value, not in_function))
            elif isinstance(child, ast.Import):
                found.extend((alias.name, not in_function) for alias in child.names)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    package = module.split('.') if is_package else module.split('.')[:-1]
                    base = package[:len(package) - child.level + 1]
                    prefix = '.'.join(base + ([child.module] if child.module else []))
                else:
                    prefix = child.module or ''
                for alias in child.names:
                    candidate = f'{prefix}.{alias.name}'
                    found.append((candidate if candidate in modules else prefix, not in_function))
            visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(tree, False)
    return found


IMPORTS = {name: imports_of(path.read_text(), name, path.name == '__init__.py', set(MODULES))
           for name, path in MODULES.items()}


def _target(name: str, modules: Iterable[str]) -> str | None:
    """The project module an import loads (the longest known prefix), or None for other packages."""
    parts = name.split('.')
    for n in range(len(parts), 0, -1):
        if '.'.join(parts[:n]) in modules:
            return '.'.join(parts[:n])
    return None


def ros_kind(name: str) -> str | None:
    """'rclpy' for the client library and its tools, 'msgs' for a message package, None otherwise."""
    top = name.split('.')[0]
    if top in ROS_NAMES:
        return 'rclpy'
    if top.endswith(('_msgs', '_srvs', '_interfaces')):
        return 'msgs'
    return None


def project_edges(imports: dict[str, list[tuple[str, bool]]]) -> Iterator[tuple[str, str, bool]]:
    """(module, project module it imports, at load time?)."""
    for module, found in imports.items():
        for name, at_load in found:
            target = _target(name, imports)
            if target is not None and target != module:
                yield module, target, at_load


def upward_imports(imports: dict[str, list[tuple[str, bool]]]) -> list[str]:
    out = []
    for module, target, _ in project_edges(imports):
        src, dst = layer_of(module), layer_of(target)
        if RANKS[dst] > RANKS[src]:
            out.append(f'{module} ({src}) imports {target} ({dst})')
        elif src == 'msg_conversions' and dst != src and target not in MSG_CONVERSIONS_MAY_IMPORT:
            out.append(f'{module} (msg_conversions) imports {target}: only ROS messages, conventions and errors')
    return out


def ros_status(imports: dict[str, list[tuple[str, bool]]]) -> dict[str, str]:
    """Per module: 'yes' (rclpy when loaded), 'messages only', 'lazily' (in functions only) or 'no',
    following project imports (an import in a function makes everything behind it lazy)."""
    at_load = {m: {kind for name, loaded in found if loaded for kind in [ros_kind(name)] if kind}
               for m, found in imports.items()}
    lazy = {m: any(ros_kind(name) and not loaded for name, loaded in found) for m, found in imports.items()}
    edges = list(project_edges(imports))
    changed = True
    while changed:
        changed = False
        for module, target, loaded in edges:
            if loaded and not at_load[target] <= at_load[module]:
                at_load[module] |= at_load[target]
                changed = True
            if not lazy[module] and (lazy[target] or (not loaded and at_load[target])):
                lazy[module] = True
                changed = True
    return {m: 'yes' if 'rclpy' in at_load[m] else 'messages only' if at_load[m] else 'lazily' if lazy[m]
            else 'no' for m in imports}


def cycles(imports: dict[str, list[tuple[str, bool]]]) -> list[list[str]]:
    """The import circles: strongly connected components of more than one module (Tarjan)."""
    edges: dict[str, set[str]] = {m: set() for m in imports}
    for module, target, _ in project_edges(imports):
        edges[module].add(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            connect(v)
    return found


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_no_module_imports_a_layer_above_its_own():
    upward = upward_imports(IMPORTS)
    assert not upward, '\n'.join(upward)


def test_dynamics_soil_and_sim_never_import_ros():
    status = ros_status(IMPORTS)
    reaching = [f'{m}: {status[m]}' for m in MODULES if layer_of(m) in NO_ROS_LAYERS and status[m] != 'no']
    assert not reaching, '\n'.join(reaching)
    assert status['excavator_dynamics'] == 'no'     # the package's __init__ runs on every import of it
    # msg_conversions: messages, or plain bytes and floats (cdr.py)
    assert {status[m] for m in MODULES if layer_of(m) == 'msg_conversions'} == {'messages only', 'no'}


def test_no_import_cycles():
    found = cycles(IMPORTS)
    assert not found, '\n'.join(' <-> '.join(c) for c in found)


def test_no_import_cycles_even_through_type_only_imports():
    """Issue 21: node.py <-> parameters.py, physics_thread.py, recording_hooks.py was a circle through their
    ``if TYPE_CHECKING:`` imports of the node (each helper held the node and reached into it)."""
    with_types = {name: imports_of(path.read_text(), name, path.name == '__init__.py', set(MODULES), type_only=True)
                  for name, path in MODULES.items()}
    found = cycles(with_types)
    assert not found, '\n'.join(' <-> '.join(c) for c in found)


def test_no_module_reads_a_private_attribute_of_rclpy():
    """Issue 21: parameters.py read ``node._parameter_overrides``. Any ``x._name`` where ``_name`` is a private
    attribute of rclpy's Node (and x is not ``self``) counts."""
    from rclpy.node import Node

    private = {name for name in vars(Node) if name.startswith('_') and not name.startswith('__')}
    private |= {'_parameter_overrides', '_parameters', '_descriptors', '_context'}   # set in Node.__init__
    found = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in private and not (
                    isinstance(node.value, ast.Name) and node.value.id in ('self', 'cls')):
                found.append(f'{path.relative_to(ROOT)}:{node.lineno}: .{node.attr}')
    assert not found, '\n'.join(found)


def test_the_checks_catch_an_upward_import_a_lazy_ros_import_and_a_cycle():
    """Made-up modules: soil lazily imports the node (upward, and ROS behind it); sim and recording import
    each other."""
    sources = {
        'excavator_dynamics.soil.model': 'def f():\n    from ..ros import node\n',
        'excavator_dynamics.ros.node': 'import rclpy\nfrom sensor_msgs.msg import JointState\n',
        'excavator_dynamics.sim.simulator': 'from excavator_dynamics.recording import bag\n',
        'excavator_dynamics.recording.bag': 'from ..sim.simulator import Simulator\n'
                                            'if TYPE_CHECKING:\n    import rclpy\nelse:\n    import yaml\n',
        'msg_conversions.state': 'from std_msgs.msg import String\nfrom excavator_dynamics.sim import simulator\n',
        'excavator_dynamics.cli': 'import importlib\ndef main():\n'
                                  '    importlib.import_module("excavator_dynamics.ros.node")\n',
    }
    names = set(sources)
    imports = {m: imports_of(src, m, False, names) for m, src in sources.items()}
    assert sorted(upward_imports(imports)) == [
        'excavator_dynamics.sim.simulator (sim) imports excavator_dynamics.recording.bag (recording)',
        'excavator_dynamics.soil.model (soil) imports excavator_dynamics.ros.node (ros)',
        'msg_conversions.state (msg_conversions) imports excavator_dynamics.sim.simulator: only ROS messages, '
        'conventions and errors',
    ]
    assert ros_status(imports) == {'excavator_dynamics.soil.model': 'lazily', 'excavator_dynamics.ros.node': 'yes',
                                   'excavator_dynamics.sim.simulator': 'no', 'excavator_dynamics.recording.bag': 'no',
                                   'msg_conversions.state': 'messages only', 'excavator_dynamics.cli': 'lazily'}
    assert cycles(imports) == [['excavator_dynamics.recording.bag', 'excavator_dynamics.sim.simulator']]
    assert ('yaml', True) in imports['excavator_dynamics.recording.bag']      # the else of TYPE_CHECKING runs


def _module_table(doc: str) -> dict[str, tuple[str, str]]:
    """A document's table of modules: file -> (layer, imports ROS?)."""
    rows = {}
    for line in (ROOT / doc).read_text().splitlines():
        m = re.match(r'^\| `([^`]+\.py)` \| (\w+) \|.*\| ([a-z ]+) \|$', line)
        if m:
            rows[m.group(1)] = (m.group(2), m.group(3).strip())
    return rows


def test_the_module_table_lists_every_module_with_its_layer_and_ros_imports():
    doc = 'docs/architecture.md'
    table = _module_table(doc)
    status = ros_status(IMPORTS)
    expected = {str(path.relative_to(ROOT)): (layer_of(m), status[m]) for m, path in MODULES.items()}
    missing = sorted(set(expected) - set(table))
    extra = sorted(set(table) - set(expected))
    wrong = [f'{f}: the table says {table[f]}, the code {expected[f]}' for f in sorted(set(table) & set(expected))
             if table[f] != expected[f]]
    assert not (missing or extra or wrong), (f'{doc}: rows missing for {missing}; rows of no module {extra}; '
                                             + '; '.join(wrong))


@pytest.mark.parametrize('package', ['excavator_dynamics', 'excavator_dynamics.dynamics', 'excavator_dynamics.soil',
                                     'excavator_dynamics.hydraulics', 'excavator_dynamics.sensors',
                                     'excavator_dynamics.sim', 'excavator_dynamics.recording',
                                     'excavator_dynamics.ros'])
def test_every_layer_package_names_its_public_api_and_each_name_resolves(package):
    """Issue 21: dynamics/, sim/, recording/ and ros/ had no ``__all__`` (users imported sim.simulator.Snapshot)."""
    import importlib
    module = importlib.import_module(package)
    assert module.__all__, package
    missing = [name for name in module.__all__ if getattr(module, name, None) is None]
    assert not missing, f'{package}: {missing}'


def test_the_command_line_parses_without_importing_the_model():
    """Building ``excavator``'s parser (``--help``, an argument error) imports neither numba, scipy nor rclpy:
    it imported the bag tools, and the model with them, 1.2 s of every call (issue 19)."""
    import subprocess
    import sys
    code = ('import sys; from excavator_dynamics.cli import build_parser; build_parser(); '
            'print(sorted(m for m in ("numba", "scipy", "rclpy") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == '[]', out.stdout
