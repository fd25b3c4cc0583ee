"""esm: declarative, batched extended-state-machine experiments for evolving UAV controllers."""

__version__ = "0.1.0"
