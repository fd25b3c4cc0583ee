# expect: {dir}/invalid_unknown_signal.yaml:4:15 criteria.low.when: unknown signal 'hh'; did you mean 'h'? in guard 'hh < 5 cm'
extends: base.yaml
criteria:
  low: {when: hh < 5 cm}
