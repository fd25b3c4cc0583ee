# expect: {dir}/invalid_negative_duration.yaml:5:27 states.idle.transitions[0].after: must be greater than zero, got '-1 s'
extends: base.yaml
states:
  idle:
    transitions: [{after: -1 s, to: flight}]
