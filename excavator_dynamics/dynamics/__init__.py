"""The multibody dynamics (Kane's equations of the paper): kernels, the model, its file, URDF export, integrators.

Pure numpy/scipy/numba; never imports ROS or any layer above it. The public names (imported on first use, so
that importing a module of the package costs only that module): :class:`ExcavatorModel`, :class:`ModelData`,
:func:`load_model`.
"""
from __future__ import annotations

from typing import Any

__all__ = ['ExcavatorModel', 'ModelData', 'load_model']


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import model
        return getattr(model, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
