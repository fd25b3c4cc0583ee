# expect: {dir}/base.yaml:15:5 states.flight: state 'flight' can never be entered from the initial state 'idle'
# expect: {dir}/base.yaml:20:13 states.flight.states.legs: state 'flight/legs' can never be entered from the initial state 'idle'
# expect: {dir}/base.yaml:20:20 states.flight.states.legs.legs: state 'flight/legs/leg1' can never be entered from the initial state 'idle'
# expect: {dir}/base.yaml:21:9 states.done: state 'done' can never be entered from the initial state 'idle'
# expect: {dir}/invalid_no_way_out.yaml:11:5 states.stuck: state 'stuck' has no way out: add a transition or make it final
extends: base.yaml
states:
  idle:
    transitions: [{after: 1 s, to: stuck}]
  stuck:
    activity: idle
