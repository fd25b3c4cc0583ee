# yaml-language-server: $schema=../docs/mission.schema.json
# Two-stage evolution (TSE): OSE until the first success, then reseed from that controller with
# +-25 % noise of each gain's range and continue on the 62 cm tether with the TSE waypoints.
extends: library/paper.yaml
name: tse
doc: Paper experiment 1, TSE arm.
experiment:
  stages:
    - {name: stage1, tether: short, waypoints: ose, until: first_success}
    - name: stage2
      tether: long
      waypoints: tse
      until: all_successful
      reseed: {from: best, noise: 25 %}
