# yaml-language-server: $schema=../docs/mission.schema.json
# One-stage evolution (OSE): the short tether and OSE waypoints until every controller succeeds.
extends: library/paper.yaml
name: ose
doc: Paper experiment 1, OSE arm.
experiment:
  stages:
    - {name: ose, tether: short, waypoints: ose, until: all_successful}
