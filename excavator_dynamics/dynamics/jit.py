"""The package's numba settings: one ``njit`` for every kernel, and an on-disk cache that cannot go stale.

numba's cache (``cache=True``) stamps a kernel with the source file that defines it, and with nothing else:
a kernel that inlines or calls a function of another file (``views.py``, ``rotations.py``, ...) would load
stale machine code after that file changed. Here every cached kernel of this package is stamped with the
digest of every source in its module's import closure within the package (:func:`closure_digest`), so an
edit to any file a kernel can reach recompiles it on its next call; kernels outside the package keep
numba's own stamps. The cache stays where numba puts it (``__pycache__`` beside the sources, or the
user-wide cache, or ``$NUMBA_CACHE_DIR``): only the stamp changes, through numba's cache-locator classes.
"""
from __future__ import annotations

import ast
import functools
import hashlib
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, cast

from numba import njit as _njit
from numba import types
from numba.core import caching

if TYPE_CHECKING:
    from numba.core.dispatcher import Dispatcher

_F = TypeVar('_F', bound=Callable[..., object])

PACKAGE_DIR = Path(__file__).resolve().parents[1]
_PACKAGE = PACKAGE_DIR.name


class _Jit(Protocol):
    """What ``njit(...)`` returns: a decorator turning a function into a numba dispatcher of the same signature
    (numba's stubs type the dispatcher's call as the function's, so mypy checks every call of a kernel)."""

    def __call__(self, fn: _F, /) -> Dispatcher[_F]: ...


def njit(**options: Any) -> _Jit:
    """numba.njit with IEEE division (inf/nan, no ZeroDivisionError checks in the hot loops), compiled once
    for each type of its arguments, not once for each constant value compiled code calls it with
    (:func:`_unliteral`)."""
    jit = _njit(error_model='numpy', **options)

    def decorate(fn: _F) -> Dispatcher[_F]:
        return _unliteral(jit(fn))
    return cast(_Jit, decorate)   # numba's stubs cannot pick the overload from **options


def _unliteral(dispatcher: Dispatcher[_F]) -> Dispatcher[_F]:
    """`dispatcher`, typing its calls from compiled code on the arguments' plain types.

    numba types a constant argument of a compiled call as its literal (``Literal[bool](True)``,
    ``Literal[int](1)``) and compiles the callee once for each value it is called with: ``rates(..., True)`` and
    ``rates(..., False)`` were two compiles of the same code (issue 19). Where a kernel wants a constant folded
    (the number of coordinates), it inlines its callee (``inline='always'``), which this does not touch.
    """
    typed = getattr(dispatcher, 'get_call_template', None)
    if typed is None:                     # NUMBA_DISABLE_JIT=1: njit returns the Python function itself
        return dispatcher

    def get_call_template(args: tuple[Any, ...], kws: dict[str, Any]) -> Any:
        return typed(tuple(types.unliteral(a) for a in args), {k: types.unliteral(v) for k, v in kws.items()})
    dispatcher.get_call_template = get_call_template  # type: ignore[method-assign, assignment]
    return dispatcher


def _module_file(module: str) -> Path | None:
    """The source of the package module `module` (dotted, from the package's name), or None."""
    parts = module.split('.')
    if parts[0] != _PACKAGE:
        return None
    base = PACKAGE_DIR.joinpath(*parts[1:])
    for candidate in (base.with_suffix('.py'), base / '__init__.py'):
        if candidate.is_file():
            return candidate
    return None


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE_DIR).with_suffix('').parts
    return '.'.join((_PACKAGE,) + (parts[:-1] if parts[-1] == '__init__' else parts))


#: A line that starts an import statement (an import can start nothing else: ruff's E701/E702 rule out
#: ``if x: import y`` and ``a; import b``), with a parenthesised name list's continuation lines.
_IMPORT_LINE = re.compile(r'^[ \t]*(?:from[ \t]+[\w.]+[ \t]+import[ \t]*(?:\([^)]*\)|[^\n]*)|import[ \t]+[^\n]*)',
                          re.MULTILINE)


def _import_statements(path: Path) -> list[ast.stmt]:
    """The import statements of the module at `path`: those lines parsed alone (parsing the whole file, at
    each process's start, took 0.3 s of the node's start-up); the whole file where one does not parse alone
    (a backslash continuation, a docstring's line that reads like an import)."""
    text = path.read_text(encoding='utf-8')
    try:
        return [stmt for line in _IMPORT_LINE.findall(text) for stmt in ast.parse(line.strip()).body]
    except SyntaxError:
        return list(ast.walk(ast.parse(text, str(path))))  # type: ignore[arg-type]


@functools.cache
def _imports(path: Path) -> frozenset[Path]:
    """The package's sources that the module at `path` imports (statically, relative or absolute)."""
    name = _module_name(path)
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found: set[Path] = set()
    for node in _import_statements(path):
        if isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split('.')
                anchor = anchor[:len(anchor) - node.level + 1]
                base = '.'.join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ''
            modules = [base] + [f'{base}.{alias.name}' for alias in node.names]   # names may be submodules
        else:
            continue
        for module in modules:
            source = _module_file(module)
            if source is not None:
                found.add(source)
    found.discard(path)
    return frozenset(found)


@functools.cache
def _closure(path: Path) -> tuple[Path, ...]:
    """`path` and every package source it reaches through imports, sorted."""
    seen = {path}
    todo = [path]
    while todo:
        for source in _imports(todo.pop()):
            if source not in seen:
                seen.add(source)
                todo.append(source)
    return tuple(sorted(seen))


@functools.cache
def _file_digest(path: Path, mtime_ns: int, size: int) -> bytes:
    return hashlib.sha256(path.read_bytes()).digest()


def closure_digest(py_file: str | Path) -> str:
    """sha256 over every package source in the import closure of the module at `py_file`."""
    digest = hashlib.sha256()
    for source in _closure(Path(py_file).resolve()):
        st = source.stat()
        digest.update(str(source.relative_to(PACKAGE_DIR)).encode())
        digest.update(_file_digest(source, st.st_mtime_ns, st.st_size))
    return digest.hexdigest()


class _ClosureStamp:
    """Mixin for numba's cache locators: this package's kernels only, stamped with :func:`closure_digest`."""

    _py_file: str

    @classmethod
    def from_function(cls, py_func: Callable[..., object], py_file: str) -> Any:
        try:
            Path(py_file).resolve().relative_to(PACKAGE_DIR)
        except ValueError:
            return None                                # not ours: numba's own locators take it
        # a mixin: the numba locator class it is mixed into (in _install) has from_function
        return super().from_function(py_func, py_file)  # type: ignore[misc]

    def get_source_stamp(self) -> str:
        return closure_digest(self._py_file)


def _install() -> None:
    """Put the stamped locators before numba's own (its order: $NUMBA_CACHE_DIR, in-tree, user-wide)."""
    impl = getattr(caching, 'CacheImpl', None) or getattr(caching, '_CacheImpl')
    if any(issubclass(c, _ClosureStamp) for c in impl._locator_classes):
        return
    bases = []
    for name in ('UserProvidedCacheLocator', 'InTreeCacheLocator', 'UserWideCacheLocator'):
        base = getattr(caching, name, None) or getattr(caching, '_' + name)
        bases.append(type(f'ClosureStamped{name}', (_ClosureStamp, base), {}))
    impl._locator_classes[:0] = bases


_install()
