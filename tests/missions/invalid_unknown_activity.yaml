# expect: {dir}/invalid_unknown_activity.yaml:5:15 states.idle.activity: unknown activity 'hover'; expected one of: idle, arm, climb, track, land, motors_off, reset
extends: base.yaml
states:
  idle:
    activity: hover
