"""`esm.jit.hot`: per-tick compiled code without numba's reference counting."""

from __future__ import annotations

import numpy as np

from esm import jit
from esm.rigs.sim import kernel, pipeline, rigid_body


def test_the_installed_numba_compiles_hot_functions_without_reference_counting() -> None:
    # a silent fallback would cost ~20 % of the sim tick: notice it here, not in a benchmark
    assert jit._NO_RC == {"_nrt": False}
    for fn in (kernel.tick_blocks, rigid_body.substep, pipeline._fly, pipeline._engine_rows, pipeline._first_holding):
        assert fn.targetoptions.get("_nrt") is False


@jit.hot()
def _sum_rows(a: np.ndarray, rows: np.ndarray) -> float:
    total = 0.0
    for r in rows:
        total += a[r].sum()
    return total


def test_a_hot_function_reads_arrays_and_views() -> None:
    a = np.arange(12.0).reshape(3, 4)
    assert _sum_rows(a, np.array([0, 2])) == a[0].sum() + a[2].sum()
