# A minimal valid mission that the invalid corpus extends.
name: base
waypoint_sets:
  hover: {rows: [[0, 0, 0.2, 0], [0.05, 0, 0.2, 10]], hold: 2 s}
tethers: {short: {length: 22 cm}}
arena: {n: [-1 m, 1 m], e: [-1 m, 1 m], h: [0 m, 1 m]}
criteria:
  tilt: {when: abs(roll) > 60 deg}
initial: idle
states:
  idle:
    activity: idle
    transitions: [{after: 1 s, to: flight}]
  flight:
    entry: [{score: start}]
    exit: [{score: stop}]
    transitions: [{criteria: all, to: done}]
    initial: legs
    states:
      legs: {legs: {to: done}}
  done: {final: true}
experiment:
  stages: [{name: s1, tether: short, waypoints: hover}]
