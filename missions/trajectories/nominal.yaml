# A clean flight of the OSE waypoints, replayed by the scripted rig for dry runs:
#   esm run missions/ose.yaml --dry-run --trajectory missions/trajectories/nominal.yaml
# Timing follows the library's state machine: preflight ends on the first tick, arming takes 1 s,
# each leg 10 s (flight from t = 1 s to 61 s), then land and reset.
doc: Nominal OSE flight, no criterion fires.
units: {t: s, n: m, e: m, h: m, roll: deg, pitch: deg, yaw: deg, current: A}
columns: [t, n, e, h, roll, pitch, yaw, current]
rows:
  - [0.0,   0.00,  0.00, 0.00, 0, 0, 40, 0]
  - [1.0,   0.00,  0.00, 0.00, 0, 0, 40, 2]
  - [2.2,   0.00,  0.00, 0.20, 0, 0, 40, 9]
  - [11.0,  0.00,  0.00, 0.20, 0, 0, 40, 9]
  - [12.6,  0.06, -0.06, 0.20, 0, 0, -5, 9]
  - [21.0,  0.06, -0.06, 0.20, 0, 0, -5, 9]
  - [22.6, -0.06,  0.06, 0.20, 0, 0, 40, 9]
  - [31.0, -0.06,  0.06, 0.20, 0, 0, 40, 9]
  - [32.6,  0.06,  0.06, 0.20, 0, 0, 85, 9]
  - [41.0,  0.06,  0.06, 0.20, 0, 0, 85, 9]
  - [42.6,  0.06,  0.06, 0.20, 0, 0, 40, 9]
  - [51.0,  0.06,  0.06, 0.20, 0, 0, 40, 9]
  - [52.6,  0.00,  0.00, 0.20, 0, 0, 40, 9]
  - [61.2,  0.00,  0.00, 0.20, 0, 0, 40, 9]
  - [62.6,  0.00,  0.00, 0.00, 0, 0, 40, 2]
  - [70.0,  0.00,  0.00, 0.00, 0, 0, 40, 0]
