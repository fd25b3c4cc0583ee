"""The default viewer layout: 3D scene and state log on the left; error plots per DoF, fitness,
PID outputs, motor PWMs and tether tension in the middle; for an experiment, a third column with
the generation statistics (fitness best/mean/worst, successes, mean CR and F, stage log). Entity
path filters only support a trailing `/**`, so every view lists the logged vehicles explicitly.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

DOFS = ("n", "e", "h", "roll", "pitch", "yaw")
_UNITS = {"n": "m", "e": "m", "h": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}


def default_blueprint(vehicles: Sequence[int], *, play_state: str = "following",
                      experiment: bool = False) -> rrb.Blueprint:
    """`play_state`: "following" (the time cursor follows the newest data: live runs, and a saved
    file opens at its end), "playing" or "paused". `experiment`: add the generation statistics."""
    vs = [int(v) for v in vehicles] or [0]
    scene = rrb.Spatial3DView(
        name="testbed", origin="/",
        contents=["+ /world/**", *[f"+ /vehicle/{v}/**" for v in vs]],
        # close to the tether envelope (the flight is within ~0.6 m of the anchor), from the south-east
        eye_controls=rrb.EyeControls3D(position=[1.0, -1.3, 0.8], look_target=[0.0, 0.0, 0.15],
                                       eye_up=[0.0, 0.0, 1.0]),
    )
    errors = rrb.Grid(*[
        rrb.TimeSeriesView(name=f"error {d} [{_UNITS[d]}]", origin="/",
                           contents=[f"+ /vehicle/{v}/error/{d}" for v in vs])
        for d in DOFS], grid_columns=2)
    fitness = rrb.TimeSeriesView(name="fitness (accumulated)", origin="/",
                                 contents=[f"+ /vehicle/{v}/fitness/total" for v in vs])
    terms = rrb.TimeSeriesView(name=f"fitness terms per tick (vehicle {vs[0]})", origin="/",
                               contents=[f"+ /vehicle/{vs[0]}/fitness/terms"])
    pid = rrb.TimeSeriesView(name="PID outputs [PWM]", origin="/", contents=[f"+ /vehicle/{v}/pid" for v in vs])
    pwm = rrb.TimeSeriesView(name="motor PWM", origin="/", contents=[f"+ /vehicle/{v}/pwm" for v in vs])
    tension = rrb.TimeSeriesView(name="tether tension [N]", origin="/",
                                 contents=[f"+ /vehicle/{v}/tether/tension" for v in vs])
    log = rrb.TextLogView(name="states and attempts", origin="/",
                          contents=[f"+ /vehicle/{v}/{leaf}" for v in vs for leaf in ("state", "attempt")])
    columns = [rrb.Vertical(scene, log, row_shares=[3, 1]),
               rrb.Vertical(errors, rrb.Tabs(fitness, terms, pid, pwm, tension), row_shares=[3, 2])]
    if experiment:
        columns.append(rrb.Vertical(
            rrb.TimeSeriesView(name="fitness per generation", origin="/", contents=["+ /experiment/fitness/**"]),
            rrb.TimeSeriesView(name="successes", origin="/", contents=["+ /experiment/successes"]),
            rrb.TimeSeriesView(name="mean CR, F (self-adaptation)", origin="/", contents=["+ /experiment/rates/**"]),
            rrb.TextLogView(name="stages, best flights", origin="/",
                            contents=["+ /experiment/stage", "+ /experiment/best_flight"]),
            row_shares=[3, 2, 2, 2]))
    return rrb.Blueprint(
        rrb.Horizontal(*columns, column_shares=[1, 1, 1][:len(columns)]),
        rrb.TimePanel(timeline="sim_time", expanded=True, play_state=play_state),  # type: ignore[arg-type]
        rrb.SelectionPanel(expanded=False),
        rrb.BlueprintPanel(expanded=False),
        auto_views=False,
    )
