# expect: {dir}/invalid_wrong_type.yaml:4:15 experiment.population: Input should be a valid integer, unable to parse string as an integer, got 'lots'
extends: base.yaml
experiment:
  population: lots
  stages: [{name: s1, tether: short, waypoints: hover}]
