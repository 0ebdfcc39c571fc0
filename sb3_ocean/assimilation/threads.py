"""One BLAS thread for the assimilation numerics.

The analysis solves small dense systems (m x m with m the number of samples, at most a few hundred) many
times per episode. OpenBLAS's threads cost more to wake than they save on such sizes: on the project's
2-core machine the per-step assimilation reward of a 5-vessel fleet took 34 ms of CPU with 2 BLAS threads
against 1.7 ms with one. The public entry points therefore run under a one-thread limit, set and restored
around each call (about 3 microseconds through a cached ``threadpoolctl`` controller), so the caller's
own BLAS settings are left as they were.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

from threadpoolctl import ThreadpoolController

F = TypeVar("F", bound=Callable[..., Any])

_controller: ThreadpoolController | None = None


def _get_controller() -> ThreadpoolController:
    global _controller
    if _controller is None:  # built on first use, after numpy and scipy have loaded their BLAS
        _controller = ThreadpoolController()
    return _controller


def single_blas_thread(func: F) -> F:
    """Decorate ``func`` to run with one BLAS thread (restored on return or error)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with _get_controller().limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
