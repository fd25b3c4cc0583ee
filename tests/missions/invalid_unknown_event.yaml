# expect: {dir}/invalid_unknown_event.yaml:5:24 states.flight.transitions[0].on: unknown rig event 'tracking_lots'; did you mean 'tracking_lost'?; known: invalid_sensor, link_lost, operator_abort, reset_done, tracking_lost
extends: base.yaml
states:
  flight:
    transitions: [{on: tracking_lots, to: done, record: erroneous}]
