"""Command-line wiring of the MAVLink parts: `esm sim-vehicle`, `esm rig check`, `esm rig restore`."""

from __future__ import annotations

import argparse
from pathlib import Path

from esm.errors import EsmError

#: the seeds the simulator's RNGs take (as `esm run --seed`: esm.cli_checks.MAX_SEED)
MAX_SEED = 2**63 - 1


def add_parsers(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    v = sub.add_parser("sim-vehicle", help="run the simulated testbed as a MAVLink 2 vehicle (ArduCopter's GCS "
                                           "protocol) on a TCP port, as SITL does")
    v.add_argument("--rig", default="sim-hexacopter", metavar="PROFILE",
                   help="sim rig profile: a file, or a name found as a mission's rig is (./rigs, rigs/ above, "
                        "then the profiles esm ships; default sim-hexacopter)")
    v.add_argument("--listen", default="tcp:127.0.0.1:5760", help="tcp:HOST:PORT (default tcp:127.0.0.1:5760; "
                                                                  "port 0 picks a free one)")
    v.add_argument("--speedup", type=float, default=1.0, help="sim time per wall time (default 1)")
    v.add_argument("--seed", type=int, default=0, help="noise, fan phase and start yaw of the simulated vehicle "
                                                       "(0..2**63-1)")
    v.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing key (32 bytes, 64 hex digits, or a passphrase); unsigned messages "
                        "are then ignored")
    v.add_argument("--lockstep", action="store_true",
                   help="advance only as far as the ground station's SYSTEM_TIME allows (deterministic at any "
                        "speedup; the mavlink-sim profile's lockstep: true)")
    v.add_argument("--vision", action="store_true",
                   help="horizontal position from received VISION_POSITION_ESTIMATE messages instead of the "
                        "sim's camera model (sets EK3_SRC1_POSXY = 6, ArduPilot's ExternalNav)")
    v.add_argument("--sched", default=None, metavar="POLICY[:PRIORITY]",
                   help="the vehicle loop's scheduling: other, fifo[:PRIORITY] or rr[:PRIORITY] (1..99, default 50; "
                        "needs CAP_SYS_NICE; esm.scheduling)")
    v.add_argument("--cpus", default=None, metavar="LIST", help="with --sched: the CPUs the loop may run on "
                                                                 "(0, 0,1, 2-3)")
    v.add_argument("--lock-memory", action="store_true", help="with --sched: lock the process's memory (mlockall)")
    v.add_argument("--cpu-latency", type=int, default=None, metavar="US",
                   help="with --sched: hold a PM QoS CPU latency request (/dev/cpu_dma_latency; 0: idle CPUs poll)")
    v.set_defaults(func=_sim_vehicle)

    r = sub.add_parser("rig", help="rig tools: preflight check of a profile, restore a vehicle's parameters")
    rs = r.add_subparsers(dest="rig_command", required=True)
    c = rs.add_parser("check", help="connect, run the preflight, print it as a table (exit 0 ready, 2 bad "
                                    "profile, 3 rig failure)")
    c.add_argument("profile", metavar="PROFILE", help="rig profile file or name (rigs/NAME.yaml)")
    c.add_argument("--out", type=Path, help="folder for the saved original parameters (default "
                                            "runs/rig-check-<profile>-<time>)")
    c.set_defaults(func=_rig_check)
    t = rs.add_parser("restore", help="write back the original parameters saved in a run folder "
                                      "(after a process died mid-run)")
    t.add_argument("folder", type=Path, metavar="RUN_DIR")
    t.add_argument("--profile", metavar="PROFILE", help="rig profile (default: the run folder's rig.yaml)")
    t.set_defaults(func=_rig_restore)


def resolve_profile(spec: str) -> Path:
    """A profile given as a file path, or as a name found the way a mission's rig is, from the
    current folder (`esm.rigs.profiles.find_profile`: ./rigs, rigs/ above, the shipped
    profiles); `rigs/NAME.yaml` that is not a file here is looked up as NAME."""
    from esm.rigs.profiles import find_profile

    p = Path(spec)
    if p.is_file():
        return p
    name = p.stem if p.suffix in (".yaml", ".yml") else spec
    return find_profile(name, Path.cwd() / "esm-command")


def _sim_vehicle(args: argparse.Namespace) -> int:
    from esm.rigs.mavlink.vehicle import serve

    if not 0 <= args.seed <= MAX_SEED:
        raise EsmError(f"--seed: expected a seed in 0..2**63-1, got {args.seed}")
    from esm.scheduling import Scheduling

    if (args.cpus is not None or args.lock_memory or args.cpu_latency is not None) and args.sched is None:
        raise EsmError("--cpus, --lock-memory, --cpu-latency: only with --sched POLICY[:PRIORITY] (the vehicle "
                       "loop's scheduling)")
    try:
        sched = Scheduling.parse(args.sched, args.cpus, args.lock_memory, args.cpu_latency) \
            if args.sched is not None else None
    except ValueError as exc:
        raise EsmError(f"--sched {args.sched}{f' --cpus {args.cpus}' if args.cpus else ''}: {exc}") from None
    try:
        return serve(resolve_profile(args.rig), args.listen, args.speedup, args.seed, args.signing_key,
                     args.lockstep, args.vision, sched)
    except ValueError as exc:
        raise EsmError(str(exc)) from None


def _rig_check(args: argparse.Namespace) -> int:
    from esm.rigs.mavlink.preflight import check_command

    return check_command(resolve_profile(args.profile), args.out)


def _rig_restore(args: argparse.Namespace) -> int:
    from esm.rigs.mavlink.preflight import restore_command

    return restore_command(args.folder, resolve_profile(args.profile) if args.profile else None)
