"""Issue 21: the docs' parameter and topic tables are generated from their one source by the MkDocs hook
docs/hooks/tables.py (``<!-- table: NAME -->`` markers), not copied and compared."""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from excavator_dynamics.recording.topics import TOPICS, resolve
from excavator_dynamics.ros.parameters import PARAMETERS

ROOT = Path(__file__).resolve().parents[1]
HOOK = ROOT / 'docs' / 'hooks' / 'tables.py'


def _hook():
    spec = importlib.util.spec_from_file_location('docs_tables_hook', HOOK)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _render(hook, page: str, markdown: str | None = None) -> str:
    text = (ROOT / 'docs' / page).read_text() if markdown is None else markdown
    return hook.on_page_markdown(text, page=SimpleNamespace(file=SimpleNamespace(src_path=page)), config={}, files=[])


def _rows(markdown: str, first_column: str) -> list[list[str]]:
    """The rows of the table whose header starts with ``first_column``, as cells."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f'| {first_column} |'))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith('|'):
            break
        rows.append([c.strip() for c in line.replace(r'\|', '\0').strip('|').split('|')])
    return [[c.replace('\0', '|') for c in row] for row in rows]


def test_the_node_page_tables_every_parameter_from_the_paramspec_table():
    page = _render(_hook(), 'node.md')
    assert not _hook().MARKER.search(page)
    rows = {row[0]: row for row in _rows(page, 'parameter')}
    assert list(rows) == [f'`{p.name}`' for p in PARAMETERS]          # every one, in the node's order
    for p in PARAMETERS:
        row = rows[f'`{p.name}`']
        assert row[4] == ('read-only' if p.read_only else 'yes'), p.name
        if p.choices is not None:                                   # as conventions.py spells them
            assert row[3].startswith(' | '.join(p.choices)), p.name
    assert rows['`soil_resistance`'][2:4] == ['`"fee"`', 'none | fee | paper']
    assert rows['`physics_rate_hz`'][1:4] == ['double', '`1000`', '10 – 20000']
    assert rows['`initial_joint_positions`'][2] == '`[NaN, NaN, NaN, NaN]`'


def test_the_topic_tables_hold_every_topic_of_topics_py():
    hook = _hook()
    node = {row[0]: row for row in _rows(_render(hook, 'node.md'), 'topic')}
    sensors = {row[0]: row for row in _rows(_render(hook, 'sensors.md'), 'topic')}
    for t in TOPICS:
        row = (sensors if t.sensor else node)[f'`{resolve(t.name)}`']
        assert row[1] == t.msgtype.replace('/msg/', '/'), t.key
        assert row[2] == ('sub' if t.direction.value == 'command' else 'pub'), t.key
        assert row[3].endswith(f', {t.depth}'), t.key
    assert len(node) + len(sensors) == len(TOPICS)


def test_an_unknown_table_marker_fails_naming_the_page_and_the_marker():
    with pytest.raises(Exception, match=r"node\.md:3: '<!-- table: paramters -->' names no table; the tables: "
                                        r'parameters, topics, sensor-topics') as info:
        _render(_hook(), 'node.md', '# The node\n\n<!-- table: paramters -->\n')
    assert type(info.value).__name__ == 'TableError'


def test_every_marker_in_the_docs_names_a_table_and_the_hook_needs_no_ros_and_no_numba(tmp_path):
    """The docs build's view: every page rendered by the hook in a process where rclpy cannot be imported;
    neither rclpy nor numba is imported."""
    (tmp_path / 'sitecustomize.py').write_text("import sys\nsys.modules['rclpy'] = None   # as if not installed\n")
    code = f'''
import importlib.util, sys
from pathlib import Path
from types import SimpleNamespace
spec = importlib.util.spec_from_file_location('hook', {str(HOOK)!r})
hook = importlib.util.module_from_spec(spec)
spec.loader.exec_module(hook)
for path in sorted(Path({str(ROOT / 'docs')!r}).glob('*.md')):
    page = SimpleNamespace(file=SimpleNamespace(src_path=path.name))
    out = hook.on_page_markdown(path.read_text(), page=page, config={{}}, files=[])
    assert not hook.MARKER.search(out), path
loaded = [m for m in ('rclpy', 'numba', 'scipy') if sys.modules.get(m) is not None]
assert not loaded, loaded
'''
    env = {**os.environ, 'PYTHONPATH': os.pathsep.join([str(tmp_path), str(ROOT), os.environ.get('PYTHONPATH', '')])}
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
