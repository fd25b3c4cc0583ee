# expect: {dir}/invalid_unknown_criterion.yaml:5:37 states.flight.transitions[0].criteria[1]: unknown criterion 'spin'; known: tilt
extends: base.yaml
states:
  flight:
    transitions: [{criteria: [tilt, spin], to: done}]
