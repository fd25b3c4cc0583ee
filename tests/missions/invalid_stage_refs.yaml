# expect: {dir}/invalid_stage_refs.yaml:5:31 experiment.stages[0].tether: unknown tether 'shrot'; known: short
# expect: {dir}/invalid_stage_refs.yaml:5:49 experiment.stages[0].waypoints: unknown waypoint set 'hovr'; known: hover
extends: base.yaml
experiment:
  stages: [{name: s1, tether: shrot, waypoints: hovr}]
