"""The model's parameters packed into one float64 array: :func:`bind` (Python) and :func:`unpack` (compiled).

numba checks the type of every argument of every call from Python, and a compiled call passes every array
as a struct of a dozen fields: a call with the model's 21 parameter arrays costs more than the dynamics it
evaluates. :func:`bind` packs them into one array (a header of offsets and shapes, then the data); the
compiled entries (bound.py) and the kernels' evaluations (kernel.py) take that array and unpack the
parameters in compiled code as unowned views (views.py). The model keeps its mass, mass centres and
inertias as views into the bound array, so that a payload change (``ModelData.set_payload``, the soil's
compiled step) reaches the kernels without packing again.
"""
from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np

from ..conventions import FloatArray
from .jit import njit
from .views import window

_CACHE = True

# (ndim) of each kernel argument, in the order of ExcavatorModel's kernel arguments (0: a scalar)
ARGUMENT_NDIMS = (0, 0, 1, 3, 2, 2, 2, 1, 2, 1, 0, 2, 2, 2, 2, 1, 1, 0, 1, 1, 1)
_HEADER = 4 * len(ARGUMENT_NDIMS)          # per argument: offset, then up to three dimensions

_A = FloatArray
#: The kernel arguments, as :func:`unpack` gives them (the order of ExcavatorModel's kernel arguments):
#: mode, gravity, mass, inertia, ell, ell_c, axes, tip, anchors, links, branch, stop_q, stop_k, stop_c,
#: contact_pts, contact_k, contact_c, ground_z, grip, lin_k, lin_c.
KernelArgs: TypeAlias = tuple[int, float, _A, _A, _A, _A, _A, _A, _A, _A, int, _A, _A, _A, _A, _A, _A, float,
                              _A, _A, _A]


def bind(args: tuple[Any, ...]) -> tuple[FloatArray, tuple[Any, ...]]:
    """Pack the kernel arguments into one array; returns it and the arguments with every array replaced by
    its view into it (so that writes to those views, e.g. a payload, reach the bound array)."""
    if len(args) != len(ARGUMENT_NDIMS):
        raise ValueError(f'bind: expected {len(ARGUMENT_NDIMS)} kernel arguments, got {len(args)}')
    header = np.zeros(_HEADER)
    chunks: list[FloatArray] = []
    offset = _HEADER
    for i, (value, ndim) in enumerate(zip(args, ARGUMENT_NDIMS)):
        data = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
        shape = np.shape(value)
        if len(shape) != ndim:
            raise ValueError(f'bind: kernel argument {i} has {len(shape)} dimensions, expected {ndim}')
        header[4 * i] = offset
        header[4 * i + 1:4 * i + 1 + ndim] = shape
        chunks.append(data)
        offset += data.size
    bound = np.concatenate([header] + chunks)
    views = []
    for i, (value, ndim) in enumerate(zip(args, ARGUMENT_NDIMS)):
        if ndim == 0:
            views.append(value)
            continue
        o = int(header[4 * i])
        shape = tuple(int(d) for d in header[4 * i + 1:4 * i + 1 + ndim])
        views.append(bound[o:o + int(np.prod(shape))].reshape(shape))
    return bound, tuple(views)


@njit(cache=_CACHE, inline='always')
def _a1(p: FloatArray, i: int) -> FloatArray:
    return window(p, int(p[4 * i]), (int(p[4 * i + 1]),))


@njit(cache=_CACHE, inline='always')
def _a2(p: FloatArray, i: int) -> FloatArray:
    return window(p, int(p[4 * i]), (int(p[4 * i + 1]), int(p[4 * i + 2])))


@njit(cache=_CACHE, inline='always')
def _a3(p: FloatArray, i: int) -> FloatArray:
    return window(p, int(p[4 * i]), (int(p[4 * i + 1]), int(p[4 * i + 2]), int(p[4 * i + 3])))


@njit(cache=_CACHE, inline='always')
def _s(p: FloatArray, i: int) -> float:
    return p[int(p[4 * i])]  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs


@njit(cache=_CACHE, inline='always')
def unpack(p: FloatArray) -> KernelArgs:
    """The kernel arguments from a bound array, every array an unowned view into it."""
    return (int(_s(p, 0)), _s(p, 1), _a1(p, 2), _a3(p, 3), _a2(p, 4), _a2(p, 5), _a2(p, 6), _a1(p, 7),
            _a2(p, 8), _a1(p, 9), int(_s(p, 10)), _a2(p, 11), _a2(p, 12), _a2(p, 13), _a2(p, 14), _a1(p, 15),
            _a1(p, 16), _s(p, 17), _a1(p, 18), _a1(p, 19), _a1(p, 20))
