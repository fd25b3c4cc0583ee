# Outer and inner transitions that hold in the same tick: the outer state's wins.
extends: base.yaml
name: precedence
states:
  flight:
    transitions:
      - {when: t_state >= 3 s, to: outer_won}
      - {criteria: all, to: done}
    initial: legs
    states:
      legs:
        legs: {to: inner_won}
  outer_won: {final: true}
  inner_won: {final: true}
  done: {final: true}
waypoint_sets:
  hover: {rows: [[0, 0, 0.2, 0], [0.05, 0, 0.2, 10]], hold: 1.5 s}
