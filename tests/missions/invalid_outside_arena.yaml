# expect: {dir}/invalid_outside_arena.yaml:5:18 waypoint_sets.hover.rows[0]: waypoint n = 1.5 m is outside the arena [-1, 1] m
extends: base.yaml
tethers: {short: {length: 3 m}}
waypoint_sets:
  hover: {rows: [[1.5, 0, 0.2, 0]], hold: 2 s}
