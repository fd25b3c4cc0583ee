"""numba conventions shared by the compiled modules (sim kernel, pipeline, guard VM, fitness).

`hot(...)` is `numba.njit(cache=True, ...)` without numba's reference counting (its private
`_nrt=False` flag). Functions on the per-tick path allocate nothing, and with reference counting
every array argument and every view taken costs an atomic increment/decrement pair per call: a
profile of the sim tick showed 20 % of its time in those two instructions. Without it, such a
function must not allocate (numba refuses `np.empty` and friends there), so entry points that
need scratch arrays use plain `numba.njit` and call `hot` functions.
"""

from __future__ import annotations

from typing import Any

import numba


def hot(**options: Any) -> Any:
    """Decorator: `numba.njit(cache=True, **options)` without reference counting."""
    return numba.njit(cache=True, _nrt=False, **options)  # type: ignore[call-overload]
