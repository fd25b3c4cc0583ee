"""The setpoint fence: no position target outside the arena box or beyond the tether's reach.

The mission's setpoints are rate limited and lie inside its arena, but the MAVLink rig does not
trust them: before a SET_POSITION_TARGET_LOCAL_NED is sent, the target (n, e, h) of the vehicle's
centre is projected into the set the vehicle may occupy:
- the box `n in [n0, n1]`, `e in [e0, e1]`, `h in [h0, h1]` (the profile's `geofence`), and
- the tether's reach: the attachment point, `attach_m` below the centre, within
  `tether_m - margin_m` of the anchor at the floor centre: |(n, e, h - attach_m)| <= reach.
Projection: onto the ball first (towards the point (0, 0, attach_m) above the anchor), then
clipping into the box; the ball and the box are convex, so alternating the two converges, and a
final shrink towards the box point nearest the ball's centre (which lies in both whenever they
meet) guarantees both hold to rounding: `clamp` never returns a point outside either
(tests/mavlink/test_rig_profile_and_tools.py checks that over random fences and inputs).

A fence whose box and tether ball do not meet has no point to send: constructing it raises
ValueError (the MAVLink rig turns that into a located error at `configure_stage`, before
anything flies), and so does a negative margin (it would move setpoints beyond the tether).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Fence:
    n_m: tuple[float, float]
    e_m: tuple[float, float]
    h_m: tuple[float, float]
    tether_m: float = math.inf
    attach_m: float = 0.0
    margin_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.margin_m >= 0.0:
            raise ValueError(f"tether_margin: expected a length >= 0 (setpoints stay this far inside the "
                             f"tether's reach), got {self.margin_m:g} m")
        if not (self.tether_m > 0.0 and self.attach_m >= 0.0):
            raise ValueError(f"the tether: expected a length > 0 and an attachment >= 0 below the centre, "
                             f"got {self.tether_m:g} m and {self.attach_m:g} m")
        if not self.reach_m > 0.0:
            raise ValueError(f"tether_margin: {self.margin_m:g} m leaves nothing of the {self.tether_m:g} m tether's "
                             "reach; expected a margin shorter than the tether")
        gap = self.gap_m()
        if gap > self.reach_m:
            raise ValueError(
                f"the geofence box n {_span(self.n_m)}, e {_span(self.e_m)}, h {_span(self.h_m)} and the "
                f"tether's reach ({self.tether_m:g} m tether, attachment {self.attach_m:g} m below the centre, "
                f"margin {self.margin_m:g} m: {self.reach_m:g} m around (0, 0, {self.attach_m:g})) do not "
                f"meet ({gap:.3g} m apart): no setpoint can satisfy both")

    def gap_m(self) -> float:
        """Distance from the tether ball's centre (0, 0, attach_m) to the box [m] (0 inside it)."""
        cn, ce, ch = _clip(0.0, self.n_m), _clip(0.0, self.e_m), _clip(self.attach_m, self.h_m)
        return math.sqrt(cn * cn + ce * ce + (ch - self.attach_m) ** 2)

    def heights_at(self, n: float, e: float) -> tuple[float, float] | None:
        """The fenced heights [m] above the point (n, e), as (low, high), or None when none is."""
        if not (self.n_m[0] <= n <= self.n_m[1] and self.e_m[0] <= e <= self.e_m[1]):
            return None
        r2 = self.reach_m ** 2 - n * n - e * e
        if r2 < 0.0:
            return None
        half = math.sqrt(r2)
        lo, hi = max(self.h_m[0], self.attach_m - half), min(self.h_m[1], self.attach_m + half)
        return (lo, hi) if lo <= hi else None

    @property
    def reach_m(self) -> float:
        return max(self.tether_m - self.margin_m, 0.0)

    def contains(self, n: float, e: float, h: float, tol: float = 1e-9) -> bool:
        in_box = (self.n_m[0] - tol <= n <= self.n_m[1] + tol and self.e_m[0] - tol <= e <= self.e_m[1] + tol
                  and self.h_m[0] - tol <= h <= self.h_m[1] + tol)
        return in_box and math.sqrt(n * n + e * e + (h - self.attach_m) ** 2) <= self.reach_m + tol

    def clamp(self, n: float, e: float, h: float) -> tuple[float, float, float]:
        """The nearest-ish point of the fenced set (module docstring); finite inputs only (a
        non-finite coordinate is replaced by the ball's centre, clipped into the box)."""
        if self.contains(n, e, h, tol=0.0):  # inside already (the first pass below returns it unchanged)
            return n, e, h
        cn, ce, ch = 0.0, 0.0, self.attach_m
        centre = (_clip(cn, self.n_m), _clip(ce, self.e_m), _clip(ch, self.h_m))
        if not all(math.isfinite(x) for x in (n, e, h)):
            n, e, h = centre
        for _ in range(8):
            n, e, h = self._to_ball(n, e, h)
            n, e, h = _clip(n, self.n_m), _clip(e, self.e_m), _clip(h, self.h_m)
            if self.contains(n, e, h, tol=0.0):
                return n, e, h
        # shrink towards a point inside both (the box point nearest the ball's centre: within the
        # reach, since the two meet -- checked at construction) until inside
        t = 1.0
        while t > 0.0:
            t *= 0.5
            p = (centre[0] + (n - centre[0]) * t, centre[1] + (e - centre[1]) * t, centre[2] + (h - centre[2]) * t)
            if self.contains(*p, tol=0.0):
                return p
        return centre

    def _to_ball(self, n: float, e: float, h: float) -> tuple[float, float, float]:
        dz = h - self.attach_m
        d = math.sqrt(n * n + e * e + dz * dz)
        r = self.reach_m
        if d <= r or not math.isfinite(r):
            return n, e, h
        k = r / d * (1.0 - 1e-12)
        return n * k, e * k, self.attach_m + dz * k


def _span(lim: tuple[float, float]) -> str:
    return f"[{lim[0]:g}, {lim[1]:g}] m"


def _clip(x: float, lim: tuple[float, float]) -> float:
    return min(max(x, lim[0]), lim[1])
