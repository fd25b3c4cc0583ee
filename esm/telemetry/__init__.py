"""Telemetry: the Rerun sink (live viewer, .rrd files), log policy, experiment streaming, replay.

esm imports this package only when a run asks for telemetry (`--viewer`, `--save FILE`, `--serve`,
`esm replay`), so plain runs never load Rerun. It needs rerun-sdk (the `viewer` extra); without
it, importing the package raises an `EsmError` that says how to install it (exit 2, no traceback).
"""

from esm.errors import EsmError

try:
    import rerun as _rerun  # noqa: F401  (the viewer extra; imported only when telemetry is asked for)
except ImportError:
    raise EsmError("Rerun telemetry (--viewer, --save, --serve, esm replay) needs rerun-sdk: "
                   "pip install -e '.[viewer]'") from None
