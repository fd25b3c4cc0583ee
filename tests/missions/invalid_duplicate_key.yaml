# expect: {dir}/invalid_duplicate_key.yaml:6:3 states.idle: duplicate key 'idle' (first at line 4)
extends: base.yaml
states:
  idle:
    activity: idle
  idle:
    activity: idle
