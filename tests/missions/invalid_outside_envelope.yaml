# expect: {dir}/invalid_outside_envelope.yaml:4:18 waypoint_sets.hover.rows[0]: waypoint (0.2, 0.1, 0.2) m puts the tether attachment 30.0 cm from the anchor, outside the 22 cm tether 'short' of stage 's1' (experiment.stages[0])
extends: base.yaml
waypoint_sets:
  hover: {rows: [[0.2, 0.1, 0.2, 0]], hold: 2 s}
