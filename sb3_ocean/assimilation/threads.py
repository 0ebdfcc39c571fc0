"""One BLAS thread for the assimilation numerics.

The analysis solves small dense systems (m x m with m the number of samples, at most a few hundred) many
times per episode. OpenBLAS's threads cost more to wake than they save on such sizes: on the project's
2-core machine the per-step assimilation reward of a 5-vessel fleet took 34 ms of CPU with 2 BLAS threads
against 1.7 ms with one. The public entry points therefore run under a one-thread limit, set and restored
around each call, so the caller's own BLAS settings are left as they were.

The limit is set on each loaded BLAS library directly, and only where it is not one thread already:
``threadpoolctl``'s ``limit`` context cost about 80 microseconds per call on that machine with numpy's
and scipy's two OpenBLAS builds loaded (2 % of a survey step with the information observation), the
direct form about 20, and about 8 when the caller already runs one thread.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

from threadpoolctl import ThreadpoolController

F = TypeVar("F", bound=Callable[..., Any])

_blas: list[Any] | None = None


def _blas_libraries() -> list[Any]:
    """The loaded BLAS libraries' ``threadpoolctl`` controllers, found once."""
    global _blas
    if _blas is None:  # found on first use, after numpy and scipy have loaded their BLAS
        _blas = [lib for lib in ThreadpoolController().lib_controllers if lib.user_api == "blas"]
    return _blas


def single_blas_thread(func: F) -> F:
    """Decorate ``func`` to run with one BLAS thread (restored on return or error)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        libs = _blas_libraries()
        previous = [lib.get_num_threads() for lib in libs]
        for lib, n in zip(libs, previous, strict=True):
            if n != 1:
                lib.set_num_threads(1)
        try:
            return func(*args, **kwargs)
        finally:
            for lib, n in zip(libs, previous, strict=True):
                if n != 1:
                    lib.set_num_threads(n)

    return wrapper  # type: ignore[return-value]
