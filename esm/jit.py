"""numba conventions shared by the compiled modules (sim kernel, pipeline, guard VM, fitness).

`hot(...)` is `numba.njit(cache=True, ...)` without numba's reference counting (its private
`_nrt=False` flag). Functions on the per-tick path allocate nothing, and with reference counting
every array argument and every view taken costs an atomic increment/decrement pair per call: a
profile of the sim tick showed 20 % of its time in those two instructions. Without it, such a
function must not allocate (numba refuses `np.empty` and friends there), so entry points that
need scratch arrays use plain `numba.njit` and call `hot` functions. Should a numba release drop
the flag, `hot` falls back to plain `njit` (same results, slower) rather than failing to import.
"""

from __future__ import annotations

from typing import Any

import numba


def _flag_supported() -> bool:
    """numba accepts unknown options at decoration and fails at compile time: ask its CPU
    target's option table instead."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return False
    return hasattr(CPUTargetOptions, "_nrt")


_NO_RC: dict[str, Any] = {"_nrt": False} if _flag_supported() else {}


def hot(**options: Any) -> Any:
    """Decorator: `numba.njit(cache=True, **options)` without reference counting."""
    return numba.njit(cache=True, **_NO_RC, **options)  # type: ignore[call-overload]
