# expect: {dir}/invalid_unreachable.yaml:5:5 states.orphan: state 'orphan' can never be entered from the initial state 'idle'
extends: base.yaml
states:
  orphan:
    activity: idle
    transitions: [{after: 1 s, to: done}]
