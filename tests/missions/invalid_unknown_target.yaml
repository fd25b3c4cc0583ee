# expect: {dir}/invalid_unknown_target.yaml:6:25 states.flight.states.legs.legs.to: unknown state 'leg9'; known: done, flight, idle, leg1, leg2, legs
extends: base.yaml
states:
  flight:
    states:
      legs: {legs: {to: leg9}}
