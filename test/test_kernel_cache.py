"""The package's numba settings (dynamics/jit.py).

numba's on-disk cache cannot go stale: an edit to a helper a cached kernel calls recompiles the kernel. The
kernel here is ``kernel.four_bar`` (dynamics/kernel.py); the edit is a constant in ``rotations._mv``, which
it calls from another file (its code compiled into the kernel's), where numba's own stamp (the kernel's
file alone) would miss it. The oracle is the same edited source run by the Python interpreter
(NUMBA_DISABLE_JIT=1). And a kernel compiles once for each type of its arguments, not once for each
constant that compiled code passes it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import numpy as np

from excavator_dynamics.dynamics import jit

_FOUR_BAR = '''
import json, sys
import numpy as np
from excavator_dynamics.dynamics import kernel
anchors = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0], [0, -0.3, 0.2], [0, 0, 0], [0, -0.35, 0.1],
                    [0, -0.1, 0.45]], dtype=float)
a6, a6d, sin_t = kernel.four_bar(0.3, anchors, np.array([0.6, 0.55]), 1, np.array([0.0, 0.1, 0.0]),
                                 np.array([1.0, 0.0, 0.0]))
print(json.dumps([*a6.tolist(), *a6d.tolist(), sin_t]))
'''
_MV_LINE = 'a[2, 0] * x0 + a[2, 1] * x1 + a[2, 2] * x2)'


def _run(root: Path, cache: Path, *, jit_disabled: bool = False) -> np.ndarray:
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(cache))
    if jit_disabled:
        env['NUMBA_DISABLE_JIT'] = '1'
    out = subprocess.run([sys.executable, '-c', _FOUR_BAR], env=env, cwd=root, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return np.array(json.loads(out.stdout.strip().splitlines()[-1]))


def test_an_edit_in_a_called_helper_recompiles_the_cached_kernel(tmp_path: Path) -> None:
    root = tmp_path / 'tree'
    shutil.copytree(jit.PACKAGE_DIR, root / jit.PACKAGE_DIR.name, ignore=shutil.ignore_patterns('__pycache__'))
    cache = tmp_path / 'numba_cache'
    before = _run(root, cache)
    assert any(cache.rglob('*kernel.four_bar*.nbi')), 'the first run wrote no cache entry for four_bar'
    assert np.array_equal(_run(root, cache), before)            # loaded from the cache: the same numbers

    rotations = root / jit.PACKAGE_DIR.name / 'dynamics' / 'rotations.py'
    source = rotations.read_text()
    assert source.count(_MV_LINE) == 1, 'rotations._mv changed: update the edit this test makes'
    rotations.write_text(source.replace(_MV_LINE, _MV_LINE.replace('x2)', 'x2 + 0.25)')))

    after = _run(root, cache)
    interpreted = _run(root, cache, jit_disabled=True)
    assert not np.allclose(after, before), 'the edit did not change the result: it tests nothing'
    np.testing.assert_allclose(after, interpreted, rtol=1e-12, atol=1e-12)


def test_the_stamp_covers_the_import_closure_and_nothing_else() -> None:
    closure = {p.relative_to(jit.PACKAGE_DIR).as_posix()
               for p in jit._closure(jit.PACKAGE_DIR / 'dynamics' / 'kernel.py')}
    # conventions.py: the array type of the kernels' annotations (FloatArray)
    assert {'dynamics/kernel.py', 'dynamics/rotations.py', 'dynamics/views.py', 'dynamics/packing.py',
            'dynamics/foundation.py', 'dynamics/jit.py', 'conventions.py'} == closure
    simulator = {p.relative_to(jit.PACKAGE_DIR).as_posix()
                 for p in jit._closure(jit.PACKAGE_DIR / 'sim' / 'simulator.py')}
    assert closure < simulator and 'hydraulics/kernel.py' in simulator
    assert not any(name.startswith(('ros/', 'recording/')) for name in simulator)


def test_the_import_lines_give_every_import_a_whole_file_parse_gives() -> None:
    """The stamp reads a module's imports from its import lines alone (a whole-file parse of every module in
    the closures was 0.3 s of each process's start): for every package module, every import statement of
    the whole file's syntax tree is among them (more is allowed: a docstring's line that reads like one)."""
    import ast

    def dumped(nodes) -> set[str]:
        return {ast.dump(n) for n in nodes if isinstance(n, (ast.Import, ast.ImportFrom))}
    for path in sorted(jit.PACKAGE_DIR.rglob('*.py')):
        whole = dumped(ast.walk(ast.parse(path.read_text(encoding='utf-8'))))
        lines = dumped(jit._import_statements(path))
        assert whole <= lines, (path, whole - lines)
    assert any(len(dumped(jit._import_statements(p))) > 5 for p in jit.PACKAGE_DIR.rglob('*.py'))


def test_contiguous_hands_the_kernels_c_arrays_whatever_the_caller_passes() -> None:
    """The model's entries pass their inputs through ``views.contiguous``, so the kernels they call compile
    for C-contiguous writable arrays only: a strided column, or a read-only array, compiled the 4- and
    10-coordinate terms a second time before (21 s for ``actuator_accelerations`` on ``y[4:8]``)."""
    import numba

    from excavator_dynamics.dynamics.views import contiguous

    @numba.njit
    def inner(b):
        b[0] += 0.0                       # writable
        return b.sum()

    @numba.njit
    def outer(a):
        return inner(contiguous(a))

    column = np.arange(12.0).reshape(4, 3)[:, 1]
    read_only = np.arange(4.0)
    read_only.flags.writeable = False
    assert numba.typeof(column).layout == 'A' and numba.typeof(read_only).mutable is False
    for a in (column, np.ascontiguousarray(column), read_only):
        assert outer(a) == a.sum()
    assert [str(sig[0]) for sig in inner.signatures] == ['array(float64, 1d, C)']


def _flagged(x: float, flag: bool) -> float:
    return x + 1.0 if flag else x - 1.0


def _calls_with_constants(x: float) -> float:
    return _flagged(x, True) + _flagged(x, False) + _flagged(x, x > 0.0)


def test_constants_passed_by_compiled_code_compile_one_specialisation() -> None:
    """numba's own njit compiles ``_flagged`` three times here (for Literal[bool](True), Literal[bool](False)
    and bool: what made the hydraulic rates compile three times, issue 19); the package's njit once."""
    import numba

    for make, specialisations in ((numba.njit, 3), (jit.njit(), 1)):
        callee = make(_flagged)
        caller = make(types.FunctionType(_calls_with_constants.__code__, {'_flagged': callee}))
        assert caller(2.0) == 3.0 + 1.0 + 3.0
        assert len(callee.signatures) == specialisations, (make, callee.signatures)


def test_no_kernel_assigns_an_array_to_a_slice_and_assign_copies_it() -> None:
    """``a[i:j] = b`` of an array b in compiled code makes numba compile its shape-error message (3 s in each
    process that compiles one, measured 24 Dec): the package's kernels copy with ``views.assign`` instead. A
    scalar filling a slice (``f[:] = 0.0``) compiles no message and is allowed."""
    import ast

    from excavator_dynamics.dynamics.views import assign

    found = []
    for path in sorted(jit.PACKAGE_DIR.rglob('*.py')):
        for fn in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if not (isinstance(fn, ast.FunctionDef) and any('njit' in ast.unparse(d) for d in fn.decorator_list)):
                continue
            for node in ast.walk(fn):
                if not isinstance(node, ast.Assign) or isinstance(node.value, ast.Constant):
                    continue
                for sub in (s for t in node.targets for s in ast.walk(t) if isinstance(s, ast.Subscript)):
                    index = sub.slice.elts if isinstance(sub.slice, ast.Tuple) else [sub.slice]
                    if any(isinstance(i, ast.Slice) for i in index):
                        found.append(f'{path.name}:{node.lineno}: {ast.unparse(node)}')
    assert not found, found
    out = np.zeros((3, 4))
    assign(out[1], np.arange(4.0))                 # a row of a C array
    assign(out[:, 2], np.array([7.0, 8.0, 9.0]))   # a strided column
    np.testing.assert_array_equal(out, [[0, 0, 7, 0], [0, 1, 8, 3], [0, 0, 9, 0]])
