"""The one place that decides how the law's inner functions are compiled."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

F = TypeVar("F", bound=Callable[..., Any])


def kernel(func: F) -> F:
    """Compile ``func`` to machine code (cached on disk; callable from Python too)."""
    compiled: Any = numba.njit(cache=True, fastmath=False, nogil=True)(func)
    return cast(F, compiled)
