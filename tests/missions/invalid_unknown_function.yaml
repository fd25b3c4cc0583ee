# expect: {dir}/invalid_unknown_function.yaml:4:16 criteria.spin.when: unknown function 'maxx'; did you mean 'max'? in guard 'maxx(abs(p), abs(q)) > 250 deg/s'
extends: base.yaml
criteria:
  spin: {when: "maxx(abs(p), abs(q)) > 250 deg/s"}
