"""The batched hierarchical state-machine engine: clocks, records, lockstep stepping."""
