# expect: {dir}/invalid_unknown_key.yaml:5:5 states.idle: unknown key 'activty'; did you mean 'activity'?
extends: base.yaml
states:
  idle:
    activty: idle
