"""Array views without reference counting, for the compiled kernels' hot paths.

numba counts references to every array it passes or slices, with an atomic increment and decrement each
time; in the dynamics kernels (tens of small arrays, a few hundred floating-point operations per body)
that traffic cost about as much as the arithmetic. A view made here from an array's data pointer has no
owner to count: the kernels' entry points turn their arguments and their one scratch array into such
views, and the arrays they come from stay alive for the whole call, as its arguments.

A view does not keep its array alive: numba frees a local array right after the last statement that names
it, so a function that takes views of a local array names it once more after its last use of a view
(:func:`keep_alive`), or passes the array itself on.

:func:`window` and :func:`keep_alive` are intrinsics: numba generates their code in place, with no function
of their own to compile or inline at each of their many call sites (issue 19). :func:`assign` copies one
array into another where ``dst[...] = src`` would compile numba's shape check.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np
from numba import carray, types
from numba.core import cgutils
from numba.extending import intrinsic, overload
from numba.np.arrayobj import populate_array

from ..conventions import FloatArray
from .jit import njit

_A = TypeVar('_A', bound=np.ndarray[Any, Any])


def _intrinsic(defn: Callable[..., tuple[Any, Any]]) -> Callable[..., Any]:
    """numba's ``intrinsic``, typed as what compiled code calls: `defn` less its first argument (the typing
    context; numba's stubs type the call as `defn`'s own). Its arguments are numba types, its result a value of
    the signature it returns."""
    return intrinsic(defn)


@_intrinsic
def _data_at(typingctx: Any, arr: Any, offset: Any) -> tuple[Any, Any]:
    """The address of arr's flat element `offset` (a C-contiguous array), as a typed pointer."""
    sig = types.CPointer(arr.dtype)(arr, offset)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        return cgutils.gep(builder, data, args[1])
    return sig, codegen


def unowned(a: _A) -> _A:
    """a as a view without reference counting (a must outlive it); a itself unless it is C-contiguous
    (a strided row of a larger array keeps its own strides)."""
    raise NotImplementedError('unowned() runs in compiled code only')


# unannotated: numba checks that this typing function's signature, annotations included, is its lambdas'
@overload(unowned, inline='always')
def _unowned(a):  # type: ignore[no-untyped-def]
    if isinstance(a, types.Array) and a.layout == 'C':
        return lambda a: carray(_data_at(a, 0), a.shape)
    return lambda a: a


def contiguous(a: _A) -> _A:
    """An input array `a` as a C-contiguous one: :func:`unowned` where it is one, else a C-contiguous copy
    (owned). The kernels an entry calls then compile for C-contiguous, writable arrays only, whatever the
    caller passes: a strided ``q`` (a column of a trajectory, ``y[4:8]`` of an integrator's state) compiled
    the 4- and 10-coordinate terms a second time, 21 s (issue 19). For inputs only: a copy's writes are lost."""
    raise NotImplementedError('contiguous() runs in compiled code only')


@overload(contiguous, inline='always')
def _contiguous(a):  # type: ignore[no-untyped-def]
    if isinstance(a, types.Array) and a.layout == 'C':
        return lambda a: carray(_data_at(a, 0), a.shape)
    return lambda a: np.ascontiguousarray(a)


def _window(typingctx: Any, a: Any, offset: Any, shape: Any) -> tuple[Any, Any]:
    """The typing and code of :func:`window`."""
    dims = [shape] if isinstance(shape, types.Integer) else list(shape)
    sig = types.Array(a.dtype, len(dims), 'C')(a, offset, shape)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        data = cgutils.gep(builder, data, args[1])
        values = [args[2]] if isinstance(shape, types.Integer) else cgutils.unpack_tuple(builder, args[2], len(dims))
        extents = [context.cast(builder, v, t, types.intp) for v, t in zip(values, dims)]
        itemsize = context.get_constant(types.intp, context.get_abi_sizeof(context.get_data_type(a.dtype)))
        strides = [itemsize]
        for extent in reversed(extents[1:]):
            strides.insert(0, builder.mul(strides[0], extent))
        out = context.make_array(signature.return_type)(context, builder)
        populate_array(out, data=data, shape=extents, strides=strides, itemsize=itemsize, meminfo=None)
        return out._getvalue()
    return sig, codegen


@njit(cache=True)
def assign(dst: FloatArray, src: FloatArray) -> None:
    """``dst[:] = src`` for 1-D arrays of one length, element by element. numba's slice assignment of an array
    checks the shapes and formats its error message in compiled code: 3 s of compile in every process that
    compiles one (measured, 24 Dec, issue 19); a wrong length here is the caller's bug, as in any kernel loop."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


#: The elements offset, offset + 1, ... of the C-contiguous a, as an unowned C-contiguous array of `shape` (an
#: int or a tuple of ints): generated in place, so that a call costs no compile of its own.
window = cast(Callable[[FloatArray, int, 'int | tuple[int, ...]'], FloatArray], intrinsic(_window))


@_intrinsic
def keep_alive(typingctx: Any, a: Any) -> tuple[Any, Any]:
    """Names `a` here (no code): its owner keeps it alive up to this point (see the module's docstring)."""
    sig = types.void(a)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return context.get_dummy_value()
    return sig, codegen
