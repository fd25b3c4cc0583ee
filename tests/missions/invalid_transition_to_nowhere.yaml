# expect: {dir}/invalid_transition_to_nowhere.yaml:5:36 states.idle.transitions[0].to: unknown state 'flihgt'; known: done, flight, idle
extends: base.yaml
states:
  idle:
    transitions: [{after: 1 s, to: flihgt}]
