# expect: {dir}/invalid_two_triggers.yaml:5:19 states.idle.transitions[0]: a transition needs exactly one of when/after/on/criteria; got when, after
extends: base.yaml
states:
  idle:
    transitions: [{after: 1 s, when: h > 1 cm, to: flight}]
