"""numba's njit as every kernel module compiles with it."""

from __future__ import annotations

from typing import Any

from numba import njit as _numba_njit


def njit(*args: Any, **kwargs: Any) -> Any:
    """numba.njit with numpy's error model: a float division by zero gives inf / nan as in the
    numpy reference, instead of a zero check per division raising ZeroDivisionError (the check
    is a branch that keeps a loop from being vectorised)."""
    kwargs.setdefault("error_model", "numpy")
    return _numba_njit(*args, **kwargs)
