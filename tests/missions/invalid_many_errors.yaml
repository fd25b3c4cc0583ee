# expect: {dir}/invalid_many_errors.yaml:6:13 criteria.a.when: cannot compare h (length, m) with 5 deg (angle, rad) in guard 'h > 5 deg'
# expect: {dir}/invalid_many_errors.yaml:7:13 criteria.b.when: unknown signal 'bogus' in guard 'bogus > 1 m'
# expect: {dir}/invalid_many_errors.yaml:10:27 states.idle.transitions[0].after: must be greater than zero, got '0 s'
extends: base.yaml
criteria:
  a: {when: h > 5 deg}
  b: {when: bogus > 1 m}
states:
  idle:
    transitions: [{after: 0 s, to: flight}]
