"""Issue 21: every ```python block of README.md and docs/*.md runs, so none can rot (docs/testing.md).

Each block is a test, ``<file>:<line of its fence>``, run in a fresh Python process in a temporary working
directory (files it writes stay there), with DDS on loopback in this test's own ROS domain; the functions
named ``test_*`` it defines are then called, as pytest would. A block fails on an exception, a non-zero
exit or when it does not finish within :data:`TIMEOUT_S`. An HTML comment on the line before the fence
says how to run it:

- ``<!-- snippet: skip (why) -->``: not run (it needs a running excavator_sim in another process, a GUI, a
  long run); reported as a skip with that reason;
- ``<!-- snippet: continues -->``: run after the block before it on the same page, in the same process.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
#: Wall seconds a block (with the blocks it continues) may take: a few seconds of work each, the rest margin
#: for a loaded 2-core machine.
TIMEOUT_S = 60.0

FENCE = re.compile(r'^```python[ \t]*$')
DIRECTIVE = re.compile(r'^<!--\s*snippet:\s*(?P<what>skip|continues)\b\s*(?:\((?P<why>.*)\))?\s*-->\s*$')

#: Run in the process: the blocks (a block and those it continues: file, page pairs) in one namespace of their
#: own, then each test_* function they defined.
RUNNER = '''
import sys
namespace = {'__name__': '__main__'}
for path, page in zip(sys.argv[1::2], sys.argv[2::2]):
    exec(compile(open(path, encoding='utf-8').read(), page, 'exec'), namespace)
for name, value in list(namespace.items()):
    if name.startswith('test_') and callable(value):
        value()
'''


class Snippet(NamedTuple):
    id: str                    # 'docs/sweep.md:5': the page and the line of the fence
    code: str                  # padded with blank lines, so that a traceback's line numbers are the page's
    skip: str | None           # the reason, if not run
    continues: Snippet | None  # the block it runs after


def snippets(path: Path) -> list[Snippet]:
    """The page's ```python blocks, with their directives."""
    rel = path.relative_to(ROOT).as_posix()
    lines = path.read_text(encoding='utf-8').splitlines()
    found: list[Snippet] = []
    i = 0
    while i < len(lines):
        if not FENCE.match(lines[i]):
            i += 1
            continue
        end = next((j for j in range(i + 1, len(lines)) if lines[j].startswith('```')), None)
        assert end is not None, f'{rel}:{i + 1}: the ```python block is not closed'
        before = next((lines[k] for k in range(i - 1, -1, -1) if lines[k].strip()), '')
        directive = DIRECTIVE.match(before.strip())
        if before.strip().startswith('<!-- snippet') and directive is None:
            raise AssertionError(f'{rel}:{i}: {before.strip()!r} is no snippet directive: '
                                 '<!-- snippet: skip (why) --> or <!-- snippet: continues -->')
        skip = previous = None
        if directive and directive['what'] == 'skip':
            skip = directive['why'] or 'marked skip'
            assert directive['why'], f'{rel}:{i}: a skipped snippet says why: <!-- snippet: skip (why) -->'
        if directive and directive['what'] == 'continues':
            assert found, f'{rel}:{i}: <!-- snippet: continues --> before the page\'s first snippet'
            previous = found[-1]
            skip = previous.skip and f'continues {previous.id}, skipped: {previous.skip}'
        code = '\n' * (i + 1) + '\n'.join(lines[i + 1:end]) + '\n'
        found.append(Snippet(f'{rel}:{i + 1}', code, skip, previous))
        i = end + 1
    return found


SNIPPETS = [s for page in PAGES for s in snippets(page)]


def _chain(snippet: Snippet) -> list[Snippet]:
    return ([] if snippet.continues is None else _chain(snippet.continues)) + [snippet]


def test_the_docs_have_snippets_and_each_directive_stands_before_one():
    assert len(SNIPPETS) >= 5
    for page in PAGES:
        text = page.read_text(encoding='utf-8').splitlines()
        for n, line in enumerate(text):
            if line.strip().startswith('<!-- snippet'):
                nxt = next((x for x in text[n + 1:] if x.strip()), '')
                where = f'{page.relative_to(ROOT)}:{n + 1}'
                assert FENCE.match(nxt), f'{where}: {line.strip()} stands before no ```python block'


@pytest.mark.parametrize('snippet', SNIPPETS, ids=[s.id for s in SNIPPETS])
def test_the_snippet_runs(snippet: Snippet, tmp_path: Path, ros_domain_id: int):
    if snippet.skip:
        pytest.skip(snippet.skip)
    env = {**os.environ,
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_LOCALHOST_ONLY': '1', 'ROS_DOMAIN_ID': str(ros_domain_id),
           'FASTDDS_DEFAULT_PROFILES_FILE': str(ROOT / 'config' / 'fastdds_loopback.xml'),
           'AMENT_PREFIX_PATH': os.environ.get('AMENT_PREFIX_PATH', str(Path(sys.executable).parents[1])),
           'PYTHONPATH': os.pathsep.join([str(ROOT), os.environ.get('PYTHONPATH', '')]),
           'MPLBACKEND': 'Agg'}
    runner = tmp_path / '_snippet_runner.py'
    runner.write_text(RUNNER)
    args = []
    for k, part in enumerate(_chain(snippet)):
        (tmp_path / f'_snippet_{k}.py').write_text(part.code)
        args += [str(tmp_path / f'_snippet_{k}.py'), part.id.rpartition(':')[0]]
    try:
        out = subprocess.run([sys.executable, str(runner), *args], cwd=tmp_path, env=env, capture_output=True,
                             text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f'{snippet.id}: the snippet did not finish within {TIMEOUT_S:g} s (write it shorter, or mark it '
                    f'<!-- snippet: skip (why) -->); its output:\n{_text(exc.stdout)}{_text(exc.stderr)}')
    assert out.returncode == 0, f'{snippet.id}: the snippet failed (exit {out.returncode}):\n{out.stdout}{out.stderr}'


def _text(output: bytes | str | None) -> str:
    return output.decode(errors='replace') if isinstance(output, bytes) else (output or '')
