# yaml-language-server: $schema=../docs/mission.schema.json
# The paper's generalisation test: the unseen waypoint set on the long (TSE stage-2) tether.
extends: library/paper.yaml
name: generalisation
doc: Unseen waypoints, long tether, away from significant ground effect.
experiment:
  stages:
    - {name: unseen, tether: long, waypoints: unseen, until: all_successful}
