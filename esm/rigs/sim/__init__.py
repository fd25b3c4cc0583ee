"""The simulated testbed rig: profile (YAML), numba kernel, and the `SimRig` plugin."""
