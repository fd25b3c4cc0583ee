# expect: {dir}/invalid_unknown_unit.yaml:4:41 waypoint_sets.hover.hold: unknown unit 'fortnights' in 'fortnights'; known units: %, 1, A, Hz, N, cm, deg, g, h, kg, km, m, mA, min, mm, ms, rad, s, us
extends: base.yaml
waypoint_sets:
  hover: {rows: [[0, 0, 0.2, 0]], hold: 2 fortnights}
