"""`esm run ... --viewer | --save FILE.rrd | --serve [--log POLICY]`: the telemetry side of the CLI.

`esm.cli` imports this module only when one of those flags is given, so a plain run never
imports Rerun.
"""

from __future__ import annotations

import atexit
import sys
import time
from argparse import Namespace
from dataclasses import dataclass, field
from typing import Any

from esm.errors import EsmError
from esm.telemetry.policy import LogPolicy


@dataclass
class Telemetry:
    stream: Any
    observers: list[Any]
    server: Any = None
    save: Any = None
    vehicles: list[int] = field(default_factory=list)

    @classmethod
    def open(cls, args: Namespace, batch: int, loaded: Any) -> Telemetry:
        policy = LogPolicy.parse(args.log)
        if args.save is not None and args.save.suffix != ".rrd":
            raise EsmError(f"--save: expected a file name ending in .rrd, got '{args.save}'")
        from esm.telemetry.blueprint import default_blueprint
        from esm.telemetry.sink import RerunSink
        from esm.telemetry.viewer import open_stream, serve_web

        vehicles = policy.vehicles(max(batch, 1))
        server = serve_web() if args.serve else None
        if server is not None:
            atexit.register(server.stop)
            print(f"rerun web viewer: {server.url}", file=sys.stderr, flush=True)
        stream = open_stream(viewer=args.viewer, save=args.save, serve=server,
                             blueprint=default_blueprint(vehicles), application_id=f"esm:{loaded.mission.name}")
        return cls(stream, [RerunSink(stream, vehicles)], server, args.save, vehicles.tolist())

    def close(self) -> None:
        """Flush the recording; with --serve keep the web viewer up until Ctrl-C."""
        self.stream.flush()
        if self.save is not None:
            print(f"saved recording {self.save} (vehicles {self.vehicles}); open it with: rerun {self.save}",
                  file=sys.stderr)
        if self.server is None:
            self.stream.disconnect()
            return
        print(f"serving {self.server.url} - press Ctrl-C to stop", file=sys.stderr, flush=True)
        try:
            while self.server.process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.stream.disconnect()
            self.server.stop()
