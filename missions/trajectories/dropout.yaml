# The camera loses the LED at t = 8 s: the attempt is erroneous (not scored), the vehicle is
# recovered and the candidate flies again; this recording stays on the floor, so the second
# attempt ends by no_takeoff.
doc: Tracking lost mid-flight, then a retry that never takes off.
units: {t: s, n: m, e: m, h: m, roll: deg, pitch: deg, yaw: deg}
columns: [t, n, e, h, roll, pitch, yaw]
rows:
  - [0.0,  0.00, 0.00, 0.00, 0, 0, 40]
  - [1.0,  0.00, 0.00, 0.00, 0, 0, 40]
  - [2.2,  0.00, 0.00, 0.20, 0, 0, 40]
  - [8.0,  0.00, 0.00, 0.20, 0, 0, 40]
  - [9.5,  0.00, 0.00, 0.00, 0, 0, 40]
  - [90.0, 0.00, 0.00, 0.00, 0, 0, 40]
events:
  - {at: 8 s, event: tracking_lost}
