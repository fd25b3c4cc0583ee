# MAVLink rig to ArduCopter 3.6 or newer, SITL or a real vehicle (docs/real-vehicles.md).
# The paper's genome has 18 genes; ArduCopter's cascade offers these 18 tunables, assigned in
# genome order (esm.control.gains): the rate loops to roll/pitch/yaw, the vertical acceleration
# PID to h, the horizontal velocity PID to n, and the three position/velocity P gains to e.
# This is not the paper's controller: the genes are ArduCopter's gains, each gene's box
# (0, l_cmd/l_er] mapped linearly onto the parameter's documented range [min, max].
#
# Bounds: the @Range of each parameter in ArduPilot's parameter documentation (the Complete
# Parameter List, https://ardupilot.org/copter/docs/parameters.html, generated from the @Range
# lines in libraries/AC_AttitudeControl/AC_AttitudeControl_Multi.cpp and AC_PosControl.cpp).
# Names per firmware: Copter 4.7 renamed the position-controller family ("Parameter Name
# Changes", https://ardupilot.org/copter/docs/common-param-name-changes.html; ArduPilot wiki
# PR 7482: PSC_ACCZ_P/I became PSC_D_ACC_P/I "with values scaled 10x smaller", PSC_VELZ_P became
# PSC_D_VEL_P; wiki PR 7521: PSC_NE_POS_P and PSC_D_POS_P). The 4.7 PSC_D_ACC_* ranges are the
# 3.6-4.6 ranges divided by 10 (the conversion); for PSC_D_ACC_D the same scaling is assumed.
# The firmware version comes from AUTOPILOT_VERSION; a name the vehicle lacks stops the preflight.
# `firmware:` says which version's names the run's gain space (stored with the run before the
# vehicle is connected) carries; connect refuses a vehicle whose version maps to other names.
plugin: mavlink
name: mavlink-arducopter
doc: ArduCopter (SITL or real) over MAVLink 2; ATC_RAT_* and PSC_* tunables.
connection: tcp:127.0.0.1:5760       # SITL's first serial port; a real vehicle e.g. /dev/ttyACM0,115200 or udpin:0.0.0.0:14550
mavlink: 2
system_id: 1                         # SYSID_THISMAV (MAV_SYSID in 4.7)
component_id: 1
gcs_system_id: 255                   # SYSID_MYGCS (MAV_GCS_SYSID in 4.7) must match for failsafes
gcs_component_id: 190
signing_key_file: null               # set up signing on the vehicle first (MAVProxy: signing setup)
clock: realtime                      # a real vehicle: the wall clock at the mission's 250 Hz
telemetry_rates:                     # ArduCopter streams at most ~ the main loop rate (400 Hz)
  ATTITUDE: 250 Hz
  LOCAL_POSITION_NED: 50 Hz
  NAV_CONTROLLER_OUTPUT: 50 Hz
  EXTENDED_SYS_STATE: 10 Hz
  EKF_STATUS_REPORT: 10 Hz
  SYS_STATUS: 5 Hz
  BATTERY_STATUS: 5 Hz
link:
  heartbeat_timeout: 3 s
  telemetry_timeout: 0.5 s
  connect_timeout: 30 s
params: {timeout: 1 s, retries: 3}
arena_origin: [0 m, 0 m, 0 m]        # EKF origin on the floor centre (set it so, or measure the offset)
termination: land
start_tolerance: 10 cm
takeoff_height: 20 cm
reset_height: 25 cm                  # inside the fence on the shortest tether: the OSE stage's 22 cm, attached
                                     # 8 cm below the centre, less tether_margin 2 cm, reaches 28 cm above the
                                     # start pose (was 30 cm, outside it); 25 cm keeps 3 cm for the climb's
                                     # overshoot and stays above takeoff_height (assumed, not flown)
geofence: {n: [-1.3 m, 1.3 m], e: [-1.3 m, 1.3 m], h: [0 m, 1.7 m]}
tether_margin: 2 cm
tether_params: null                  # a real tether: the operator fits the stage's tether
saturation_value: null               # ArduCopter reports no PID saturation: f_l counts none
allowed_modes: [STABILIZE, ALT_HOLD, LOITER, GUIDED, LAND]
# Indoors without GPS (the paper's testbed): forward the overhead camera's LED position as
# VISION_POSITION_ESTIMATE (ArduPilot external navigation: EK3_SRC1_POSXY = 6, VISO_TYPE set; see
# docs/real-vehicles.md "Indoors without GPS"). Uncomment and point at the camera and its calibration:
# vision_position:
#   source: 0                   # camera index, video file, stream URL
#   calibration: camera.yaml    # `esm camera calibrate` output, relative to this file
#   rate: 60 Hz
#   lost_after_frames: 3
#   recover_after_frames: 2
#   led_above_centre: 4 cm
#   position_std: 1 mm
firmware: null                       # REQUIRED before a run: your vehicle's version, e.g. "4.6" or "4.7" (esm rig check prints it)
tunables:
  - {gene: roll_P, param: ATC_RAT_RLL_P, min: 0.01, max: 0.5, unit: 's/rad', source: 'AC_AttitudeControl_Multi.cpp @Range'}
  - {gene: roll_I, param: ATC_RAT_RLL_I, min: 0.01, max: 2.0, unit: '1/rad'}
  - {gene: roll_D, param: ATC_RAT_RLL_D, min: 0.0, max: 0.05, unit: 's^2/rad'}
  - {gene: pitch_P, param: ATC_RAT_PIT_P, min: 0.01, max: 0.5, unit: 's/rad'}
  - {gene: pitch_I, param: ATC_RAT_PIT_I, min: 0.01, max: 2.0, unit: '1/rad'}
  - {gene: pitch_D, param: ATC_RAT_PIT_D, min: 0.0, max: 0.05, unit: 's^2/rad'}
  - {gene: yaw_P, param: ATC_RAT_YAW_P, min: 0.10, max: 2.50, unit: 's/rad'}
  - {gene: yaw_I, param: ATC_RAT_YAW_I, min: 0.010, max: 1.0, unit: '1/rad'}
  - {gene: yaw_D, param: ATC_RAT_YAW_D, min: 0.0, max: 0.02, unit: 's^2/rad'}
  - gene: h_P
    source: AC_PosControl.cpp @Range (PSC_ACCZ_P 0.2-1.5); 4.7 divided by 10 (wiki PR 7482)
    versions:
      "3.6": {param: PSC_ACCZ_P, min: 0.2, max: 1.5}
      "4.7": {param: PSC_D_ACC_P, min: 0.02, max: 0.15}
  - gene: h_I
    versions:
      "3.6": {param: PSC_ACCZ_I, min: 0.0, max: 3.0}
      "4.7": {param: PSC_D_ACC_I, min: 0.0, max: 0.3}
  - gene: h_D
    versions:
      "3.6": {param: PSC_ACCZ_D, min: 0.0, max: 0.4}
      "4.7": {param: PSC_D_ACC_D, min: 0.0, max: 0.04}
  - gene: n_P
    versions:
      "3.6": {param: PSC_VELXY_P, min: 0.1, max: 6.0}
      "4.7": {param: PSC_NE_VEL_P, min: 0.1, max: 6.0}
  - gene: n_I
    versions:
      "3.6": {param: PSC_VELXY_I, min: 0.02, max: 1.0}
      "4.7": {param: PSC_NE_VEL_I, min: 0.02, max: 1.0}
  - gene: n_D
    versions:
      "3.6": {param: PSC_VELXY_D, min: 0.0, max: 1.0}
      "4.7": {param: PSC_NE_VEL_D, min: 0.0, max: 1.0}
  - gene: e_P
    versions:
      "3.6": {param: PSC_POSZ_P, min: 1.0, max: 3.0}
      "4.7": {param: PSC_D_POS_P, min: 1.0, max: 3.0}
  - gene: e_I
    versions:
      "3.6": {param: PSC_VELZ_P, min: 1.0, max: 8.0}
      "4.7": {param: PSC_D_VEL_P, min: 1.0, max: 8.0}
  - gene: e_D
    versions:
      "3.6": {param: PSC_POSXY_P, min: 0.5, max: 2.0}
      "4.7": {param: PSC_NE_POS_P, min: 0.5, max: 2.0}
