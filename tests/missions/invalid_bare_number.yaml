# expect: {dir}/invalid_bare_number.yaml:4:19 criteria.low.when: 5 has no unit; write e.g. '5 m' in guard 'h < 5'
extends: base.yaml
criteria:
  low: {when: h < 5}
