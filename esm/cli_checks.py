"""How the `esm` command fails: one line on stderr with what, where and a hint, and an exit code.

`guarded(func, args)` runs a subcommand and maps what it raises (`esm.errors.ExitCode`):
  0 OK            the command did what was asked
  1 FAILED        it ran and found a failure (a replay that differs, a run whose every flight was
                  erroneous, unreadable runs in `esm runs`), or the environment failed it: the
                  disk is full, a file cannot be written (`OSError`, the run store's write errors)
  2 BAD_INPUT     bad input (`EsmError`: every problem, one line each; bad options and values)
  3 RIG_FAILURE   the rig failed (`RigError`)
  130 INTERRUPTED Ctrl-C (SIGINT); SIGTERM and SIGHUP end the process the same way
A closed stdout (`esm runs | head`) ends the command quietly with 0. Anything else is a bug and
keeps its traceback.

`check_run_options(args)` refuses `esm run` options that do not apply to the chosen mode, naming
the mode they need, instead of ignoring them.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sqlite3
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NoReturn

from esm.errors import EsmError, ExitCode, RigError

MAX_SEED = 2**63 - 1


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP arrived: unwinds like Ctrl-C (every `finally` runs: the rig's abort, the
    store's close, telemetry children stopped), then exit 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def terminate_on_signals() -> Iterator[None]:
    """While inside, SIGTERM and SIGHUP raise `Terminated` in the main thread, and SIGINT raises
    KeyboardInterrupt (Python's own handler, in place of `esm.__main__`'s exit-at-once handler of
    the start-up)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGHUP)}
    if signal.getsignal(signal.SIGINT) != signal.SIG_IGN:  # an ignored SIGINT (nohup, a background job) stays so
        old[signal.SIGINT] = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (`esm run: error: ...; see esm run --help`), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(ExitCode.BAD_INPUT, f"{self.prog}: error: {message}; see {self.prog} --help\n")


def seed(text: str) -> int:
    """An argparse type: an integer seed in [0, 2**63 - 1] (what the rigs' RNGs take)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected a seed in 0..2**63-1, got {text}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected at least 1, got {value}")
    return value


def check_run_options(args: argparse.Namespace) -> None:
    """Raise `EsmError` for `esm run` options that the chosen mode would ignore."""
    one = args.gains is not None or args.dry_run
    if args.dry_run and args.gains is not None:
        raise EsmError("--gains flies fixed gains on the mission's rig and --dry-run replays trajectories on the "
                       "scripted rig; give one of them")
    if not one:
        given = [opt for opt, on in (("--batch", args.batch is not None), ("--stage", args.stage is not None),
                                     ("--json", args.json), ("--realtime", args.realtime),
                                     ("--trajectory", bool(args.trajectory)), ("--sched", args.sched is not None),
                                     ("--cpus", args.cpus is not None), ("--lock-memory", args.lock_memory),
                                     ("--cpu-latency", args.cpu_latency is not None)) if on]
        if given:
            raise EsmError(f"{', '.join(given)}: only with --gains (one evaluation of fixed gains) or --dry-run "
                           "(trajectory replay); an experiment flies the mission's stages and population")
        return
    if args.trajectory and not args.dry_run:
        raise EsmError("--trajectory: only with --dry-run (the scripted rig replays trajectories)")
    experiment = [opt for opt, on in (("--out", args.out is not None), ("--resume", args.resume is not None),
                                      ("--repeats", args.repeats != 1), ("--executor", args.executor != "local"),
                                      ("--acceptance", args.acceptance is not None)) if on]
    if experiment:
        mode = "--gains" if args.gains is not None else "--dry-run"
        raise EsmError(f"{', '.join(experiment)}: only for an experiment (esm run FILE without --gains/--dry-run); "
                       f"{mode} flies one evaluation and stores nothing")
    if args.batch is not None and args.batch < 1:
        raise EsmError(f"--batch: expected at least 1 vehicle, got {args.batch}")
    if (args.cpus is not None or args.lock_memory or args.cpu_latency is not None) and args.sched is None:
        raise EsmError("--cpus, --lock-memory, --cpu-latency: only with --sched POLICY[:PRIORITY] (the control "
                       "loop's scheduling)")


def guarded(func: Callable[[argparse.Namespace], Any], args: argparse.Namespace) -> int:
    """Run `func(args)`; every expected failure becomes one line on stderr and its exit code."""
    from esm.experiment.children import hold, stop_children
    from esm.experiment.store import StoreWriteError

    try:
        code = int(func(args) or ExitCode.OK)
        hold()  # a native viewer stays open until its window is closed, then dies with esm
        return code
    except EsmError as exc:
        _say(str(exc))
        return ExitCode.BAD_INPUT
    except RigError as exc:
        _say(f"rig failure: {exc}")
        return ExitCode.RIG_FAILURE
    except Terminated as exc:
        _say(f"terminated ({signal.Signals(exc.signum).name})")
        return 128 + exc.signum
    except KeyboardInterrupt:
        _say("interrupted")
        return ExitCode.INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return ExitCode.OK
    except StoreWriteError as exc:
        _say(str(exc))
        return ExitCode.FAILED
    except sqlite3.Error as exc:
        store = _store_read(args)
        if store is not None:  # the run folder given to read (show, export, replay) is damaged: bad input
            from esm.experiment.store import damaged

            _say(str(damaged(store, exc)))
            return ExitCode.BAD_INPUT
        _say(f"run store error: {exc}; hint: check the run folder (disk space, permissions)")
        return ExitCode.FAILED
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        _say(f"{where}{exc.strerror or exc}; hint: check the path, its permissions and free disk space")
        return ExitCode.FAILED
    finally:
        stop_children()  # the viewer children never outlive the command (esm.experiment.children)


def _store_read(args: argparse.Namespace) -> Path | None:
    """The run store of the command's RUN_DIR argument (`esm show`, `export`, `replay`), if it has one."""
    folder = getattr(args, "folder", None)
    return folder / "run.db" if isinstance(folder, Path) and (folder / "run.db").is_file() else None


def _say(text: str) -> None:
    with contextlib.suppress(OSError):
        print(text, file=sys.stderr, flush=True)


def _quiet_stdout() -> None:
    """The reader of stdout went away: send the rest (and the exit flush) to /dev/null."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
