"""MkDocs hook (mkdocs.yml ``hooks:``): the docs' parameter and topic tables, generated from their one source.

A page asks for a table with a marker on a line of its own, ``<!-- table: NAME -->``; the hook replaces it
with the Markdown table before the page is rendered (``on_page_markdown``). The tables:

- ``parameters``: the ``excavator_sim`` node's parameters, from
  ``excavator_dynamics.ros.parameter_table.PARAMETERS`` (the ``ParamSpec`` table the node declares);
- ``topics``: the node's topics but the sensors', from ``excavator_dynamics.recording.topics.TOPICS`` (the
  table the node, the recorder and the bag tools use);
- ``sensor-topics``: the sensor topics (``sensors: true``), from the same table.

A marker naming no table stops the build with the page and the marker. Both sources import no ROS and
compile nothing (no rclpy, no numba), so the docs build needs neither; ``test/test_docs_tables.py`` renders
the pages through this hook with rclpy hidden.
"""
from __future__ import annotations

import math
import posixpath
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:        # the package of this checkout, installed or not (imported here, on load:
    sys.path.insert(0, str(ROOT))    # MkDocs puts sys.path back once the hooks are loaded)

from excavator_dynamics.recording.topics import TOPICS, Direction, Durability, Reliability, resolve  # noqa: E402
from excavator_dynamics.ros.parameter_table import PARAMETERS  # noqa: E402

try:
    from mkdocs.exceptions import PluginError as _BuildError
except ImportError:                  # rendered by the tests without MkDocs installed
    _BuildError = ValueError

MARKER = re.compile(r'^<!--\s*table:\s*(?P<name>[^\s>]*)\s*-->[ \t]*$', re.M)


class TableError(_BuildError):
    """A table marker that names no table (MkDocs reports it and stops the build)."""


def _number(x: float) -> str:
    if isinstance(x, float) and math.isnan(x):
        return 'NaN'
    if isinstance(x, int) or (x == int(x) and abs(x) < 1e5):
        return str(int(x))
    return f'{x:g}'.replace('e+0', 'e').replace('e+', 'e').replace('e-0', 'e-')


def _default(value: Any) -> str:
    if isinstance(value, bool):
        return f'`{str(value).lower()}`'
    if isinstance(value, str):
        return f'`"{value}"`'
    if isinstance(value, list):
        return '`[' + ', '.join(_number(v) for v in value) + ']`'
    return f'`{_number(value)}`'


def _type(value: Any) -> str:
    """The parameter's ROS type, as its default gives it (rclpy declares it from the default)."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, list):
        return 'double[]'
    return 'string'


def _prose(text: str, page_path: str) -> str:
    """A description as a table cell: pipes escaped, ``~/topic`` as code, ``docs/x.md`` as a link."""
    text = text.replace('|', r'\|')
    text = re.sub(r'(?<![`\w])(~/[\w/]*\w(?:/\.\.\.)?)', r'`\1`', text)
    here = posixpath.dirname(page_path)
    return re.sub(r'\bdocs/([\w/-]+\.md)\b',
                  lambda m: f'[{posixpath.splitext(posixpath.basename(m.group(1)))[0]}]'
                            f'({posixpath.relpath(m.group(1), here or ".")})', text)


def _table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return '\n'.join(lines)


def parameters_table(page_path: str = 'node.md') -> str:
    rows = []
    for p in PARAMETERS:
        limits = []
        if p.range is not None:
            limits.append(f'{_number(p.range[0])} – {_number(p.range[1])}')
        if p.choices is not None:
            limits.append(r' \| '.join(p.choices))
        if p.constraint:
            limits.append(_prose(p.constraint, page_path))
        rows.append((f'`{p.name}`', _type(p.default), _default(p.default), '; '.join(limits),
                     'read-only' if p.read_only else 'yes', _prose(p.description, page_path)))
    return _table(('parameter', 'type', 'default', 'range / choices', 'at run time', 'meaning'), rows)


def _qos(topic: Any) -> str:
    parts = ['reliable' if topic.reliability is Reliability.RELIABLE else 'best effort']
    if topic.durability is Durability.TRANSIENT_LOCAL:
        parts.append('transient local')
    return ', '.join([*parts, str(topic.depth)])


def _topic_rows(*, sensors: bool, page_path: str) -> list[tuple[str, ...]]:
    rows = []
    for t in TOPICS:
        if t.sensor != sensors:
            continue
        what = _prose(t.description, page_path)
        if t.actuation is not None:
            what = f'`actuation: {t.actuation}` only: {what}'
        msgtype = t.msgtype.replace('/msg/', '/')
        direction = 'sub' if t.direction is Direction.COMMAND else 'pub'
        rows.append((f'`{resolve(t.name)}`', msgtype, direction, _qos(t), what))
    return rows


def topics_table(page_path: str = 'node.md') -> str:
    return _table(('topic', 'type', 'dir', 'QoS', 'what'), _topic_rows(sensors=False, page_path=page_path))


def sensor_topics_table(page_path: str = 'sensors.md') -> str:
    return _table(('topic', 'type', 'dir', 'QoS', 'what'), _topic_rows(sensors=True, page_path=page_path))


TABLES: dict[str, Callable[[str], str]] = {'parameters': parameters_table, 'topics': topics_table,
                                           'sensor-topics': sensor_topics_table}


def render(markdown: str, page_path: str) -> str:
    """``markdown`` with every table marker replaced by its table.

    Raises:
        TableError: a marker names no table (the message names the page, the line and the marker).
    """
    def table(m: re.Match) -> str:
        make = TABLES.get(m.group('name'))
        if make is None:
            line = markdown.count('\n', 0, m.start()) + 1
            raise TableError(f'{page_path}:{line}: {m.group(0).strip()!r} names no table; the tables: '
                             f'{", ".join(TABLES)} (docs/hooks/tables.py)')
        return make(page_path)
    return MARKER.sub(table, markdown)


def on_page_markdown(markdown: str, page: Any, config: Any = None, files: Any = None, **_: Any) -> str:
    return render(markdown, page.file.src_path)
