"""Rig plugins: the simulated testbed and real vehicles, found by entry-point name (`esm.rigs`)."""
