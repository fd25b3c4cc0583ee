"""Telemetry: the Rerun sink (live viewer, .rrd files), log policy, replay of one flight.

Nothing here imports Rerun at package import: `policy` and `frames` are numpy-only; `sink`,
`scene`, `blueprint`, `viewer` and `replay` import `rerun` and are imported only when a run asks
for telemetry (`esm run --viewer | --save FILE | --serve`).
"""
