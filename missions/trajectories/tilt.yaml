# The vehicle rolls past 60 deg at t = 20.4 s: the roll_angle criterion ends the trial.
doc: Roll excursion in leg 2.
units: {t: s, n: m, e: m, h: m, roll: deg, pitch: deg, yaw: deg}
columns: [t, n, e, h, roll, pitch, yaw]
rows:
  - [0.0,  0.00,  0.00, 0.00, 0,  0, 40]
  - [1.0,  0.00,  0.00, 0.00, 0,  0, 40]
  - [2.2,  0.00,  0.00, 0.20, 0,  0, 40]
  - [11.0, 0.00,  0.00, 0.20, 0,  0, 40]
  - [12.6, 0.06, -0.06, 0.20, 0,  0, -5]
  - [20.0, 0.06, -0.06, 0.20, 0,  0, -5]
  - [20.6, 0.06, -0.06, 0.20, 75, 0, -5]
  - [22.0, 0.00,  0.00, 0.00, 0,  0, 20]
  - [40.0, 0.00,  0.00, 0.00, 0,  0, 20]
