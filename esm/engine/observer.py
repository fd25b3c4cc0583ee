"""Observers watch a running batch (telemetry, progress) without changing it.

The engine hands observers signal samples in chunks, so the same interface serves the per-tick
Python path (chunks of one tick) and compiled paths that advance many ticks per call:

  on_start(engine)                       once, after the models entered their initial state
  on_samples(engine, t_s, values, truth) t_s: (T,) [s]; values: (T, N_SIGNALS, K) for the
                                         observed vehicles `vehicles` (K,); truth: (T, N_TRUTH, K)
                                         or None when the rig keeps no truth
  on_enter(engine, vehicle, path, t_s)   a vehicle entered a state
  on_finish(engine)                      once, when the batch has ended
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Observer(Protocol):
    #: vehicles whose samples this observer wants, (K,) int; empty = none (events only)
    vehicles: np.ndarray

    def on_start(self, engine: Any) -> None: ...

    def on_samples(self, engine: Any, t_s: np.ndarray, values: np.ndarray, truth: np.ndarray | None) -> None: ...

    def on_enter(self, engine: Any, vehicle: int, path: str, t_s: float) -> None: ...

    def on_finish(self, engine: Any) -> None: ...
