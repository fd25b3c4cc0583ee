"""Fitness functions; `appendix_a` is the paper's per-cycle compound fitness."""
