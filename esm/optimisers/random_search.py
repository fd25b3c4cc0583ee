"""Random search baseline: every candidate is drawn uniformly from the initialisation box
(lower, upper]; population slot i keeps the fitter of itself and candidate i (one-to-one, as
`sade`), so success tracking works the same way. Candidates carry no rates (CR, F are NaN)."""

from __future__ import annotations

from typing import Any

import numpy as np

from esm.optimisers.base import Ask, as_list, from_list, keep_fitter, rng_from_state, rng_state, without_rates


class RandomSearch:
    name = "random"

    def __init__(self, lower: np.ndarray, upper: np.ndarray, *, population: int, seed: int):
        self.lower = np.asarray(lower, dtype=np.float64).copy()
        self.upper = np.asarray(upper, dtype=np.float64).copy()
        self.n = int(population)
        self.rng = np.random.default_rng(seed)
        self.x = np.zeros((self.n, len(self.lower)))
        self.fit = np.full(self.n, np.nan)
        self._pending: np.ndarray | None = None

    def initialise(self, gains: np.ndarray, fitness: np.ndarray) -> None:
        self.x = np.asarray(gains, dtype=np.float64).copy()
        self.fit = np.asarray(fitness, dtype=np.float64).copy()
        self._pending = None

    def ask(self, n: int) -> Ask:
        if n != self.n:
            raise ValueError(f"random: ask({self.n}) expected, got ask({n})")
        u = 1.0 - self.rng.random((n, len(self.lower)))
        self._pending = self.lower + u * (self.upper - self.lower)
        nan = np.full(n, np.nan)
        return Ask(self._pending.copy(), {"CR": nan, "F": nan.copy()})

    def tell(self, fitness: np.ndarray) -> np.ndarray:
        if self._pending is None:
            raise RuntimeError("random: tell() without a pending ask()")
        fitness = np.asarray(fitness, dtype=np.float64)
        win = keep_fitter(self.x, self.fit, self._pending, fitness)
        self._pending = None
        return win

    def population(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        return without_rates(self.x, self.fit)

    def state(self) -> dict[str, Any]:
        return {"name": self.name, "lower": self.lower.tolist(), "upper": self.upper.tolist(), "n": self.n,
                "rng": rng_state(self.rng), "x": self.x.tolist(), "fit": as_list(self.fit),
                "pending": None if self._pending is None else self._pending.tolist()}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> RandomSearch:
        opt = cls(np.array(state["lower"]), np.array(state["upper"]), population=state["n"], seed=0)
        opt.rng = rng_from_state(state["rng"])
        opt.x = np.array(state["x"], dtype=np.float64)
        opt.fit = from_list(state["fit"])
        opt._pending = None if state["pending"] is None else np.array(state["pending"], dtype=np.float64)
        return opt
