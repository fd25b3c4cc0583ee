# expect: {dir}/invalid_dimension_mismatch.yaml:4:15 criteria.low.when: cannot compare h (length, m) with 5 deg (angle, rad) in guard 'h > 5 deg'
extends: base.yaml
criteria:
  low: {when: h > 5 deg}
