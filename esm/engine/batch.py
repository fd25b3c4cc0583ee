"""Batched lockstep engine: N vehicles, one state-machine model each, guards vectorised.

Per tick (all numpy, Python work independent of N):
  1. the rig steps every vehicle and writes its signal rows; events come back as a list;
  2. the engine writes its rows: times, rate-limited setpoints, tracking errors;
  3. every transition that applies in some occupied leaf is evaluated for the whole batch
     (`Guard.evaluate`: (N_SIGNALS, N) -> (N,) bool); `on:` transitions read this tick's events;
  4. for each vehicle where one holds, the first in precedence order (outermost state first,
     then written order) fires as a `transitions` trigger. Events are rare (~10 per flight).
A vehicle fires at most one transition per tick. Entering a state starts its `t_state` clock.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from esm.angles import wrap_nearest_np
from esm.engine import tickvm
from esm.engine.clock import Clock, RealTimeClock, SimClock
from esm.engine.machine import borrow_machine, fire, return_machine
from esm.engine.observer import Observer
from esm.engine.pack import pack_program
from esm.engine.records import Attempt, Outcome, VehicleRecord
from esm.engine.triage import triage
from esm.errors import EsmError
from esm.mission.guards import Guard, compiled_guard
from esm.mission.load import LoadedMission
from esm.mission.program import CompiledProgram
from esm.mission.schema import Action, Setpoint
from esm.mission.tree import Kind, StateTree, TransitionNode, Trigger
from esm.rigs.base import (
    Commands,
    CompiledRig,
    PipelineArrays,
    RateRig,
    Rig,
    RigEvent,
    RunContext,
    RunFolderRig,
    ScoredRig,
    TruthRig,
)
from esm.signals import INDEX, N_SIGNALS
from esm.vocabulary import Activity

_I = INDEX
_NAMES = {i: name for name, i in INDEX.items()}
_POS = slice(_I["n"], _I["h"] + 1)
_SP = slice(_I["n_sp"], _I["yaw_sp"] + 1)
_SCREEN_EXCLUDED = frozenset({_I["t_state"]})  # differs per owning state: never screened
_SP_POS = slice(_I["n_sp"], _I["h_sp"] + 1)
_ERR_POS = slice(_I["err_n"], _I["err_h"] + 1)
_BIG = np.iinfo(np.int32).max
#: the per-tick path of a batch up to this size on a rig without a compiled pipeline runs the
#: engine's rows and guards compiled (`esm.engine.tickvm`): numpy's per-call overhead on rows this
#: short is most of the engine's cost (assumed bound: the compiled loop is per vehicle, numpy's
#: overhead per row, so a large batch gains nothing)
TICK_VM_MAX_BATCH = 64


@dataclass
class _TickVM:
    """The compiled per-tick path's program and scratch (`esm.engine.tickvm`)."""

    ids: np.ndarray  # (P,) global transition id of each local id of the program
    program: CompiledProgram  # every leaf's transitions, packed with `bits`
    bits: dict[str, int]  # event name -> its bit
    events: np.ndarray  # (N,) int64: the bits raised this tick
    fired: np.ndarray  # (N,) int64: local id that fired, -1
    stack: np.ndarray  # guard VM scratch
    slew: np.ndarray  # (4,) the largest setpoint step per tick


@dataclass
class _Plan:
    """The transitions to evaluate while a given set of leaves is occupied."""

    ids: np.ndarray  # (G_act,) global transition ids
    single: bool  # one occupied leaf: every id applies to every running vehicle
    applies: np.ndarray  # (n_leaves, G_act) bool
    rank: np.ndarray  # (n_leaves, G_act) int32 precedence, _BIG where not applicable
    plain: list[tuple[int, Guard]]  # guards that do not read t_state
    timed: list[tuple[int, list[tuple[int, Guard]]]]  # (owner depth, guards reading t_state)
    events: list[tuple[int, str]]
    held: np.ndarray  # (G_act, N) bool scratch
    program: CompiledProgram | None = None  # packed for the compiled path


class BatchEngine:
    """Runs one mission stage for a batch of vehicles on a rig."""

    def __init__(self, loaded: LoadedMission, rig: Rig, batch: int, *, stage: str | None = None,
                 clock: Clock | None = None, observers: Sequence[Observer] = (), tick_vm: bool | None = None):
        self.loaded = loaded
        self.tree: StateTree = loaded.tree(stage)
        mission = loaded.mission
        self.stage = self.tree.stage
        self.rig = rig
        # optional capabilities, checked once (isinstance on a Protocol costs microseconds)
        self._truth_rig = rig if isinstance(rig, TruthRig) else None
        self._scored_rig = rig if isinstance(rig, ScoredRig) else None
        self.n = batch
        self.dt_s = 1.0 / mission.control_rate
        caps = rig.capabilities
        self.clock = clock or (RealTimeClock(self.dt_s) if caps.realtime and not caps.self_paced
                               else SimClock(self.dt_s))
        self._declared_events = frozenset(rig.capabilities.events)
        self.max_duration_s = mission.max_duration
        wps = mission.waypoint_sets[self.stage.waypoints]
        rl = wps.rate_limits
        self._slew = (np.array([rl.ne, rl.ne, rl.h, rl.yaw]) * self.dt_s)[:, None]
        self._neg_slew = -self._slew
        self._step = np.zeros((4, batch))
        self._first_waypoint = np.array(self.tree.waypoints[0]) if self.tree.waypoints else np.zeros(4)
        tether = mission.tethers[self.stage.tether]
        self.tether_length_m = tether.length
        limits = np.array(list(mission.fitness.model_dump().values()), dtype=np.float64)
        rig.configure_stage(tether.length, tether.attach_below_centre, limits)

        self.transitions: list[TransitionNode] = [t for s in self.tree.states.values() for t in s.transitions]
        self._trigger_names = [f"t{g}" for g in range(len(self.transitions))]
        self._guards: list[Guard | None] = []
        for tr in self.transitions:
            if tr.guard is None or tr.trigger is Trigger.ON:
                self._guards.append(None)
            else:
                self._guards.append(compiled_guard(tr.guard))
        self.leaves = self.tree.leaves
        self._leaf_id = {p: i for i, p in enumerate(self.leaves)}
        g_count = len(self.transitions)
        index_of = {id(t): g for g, t in enumerate(self.transitions)}
        self._rank = np.full((len(self.leaves), g_count), _BIG, np.int32)
        for i, leaf in enumerate(self.leaves):
            for r, tr in enumerate(self.tree.transitions_for(leaf)):
                self._rank[i, index_of[id(tr)]] = r
        self._owner_depth = [self.tree.states[t.owner].depth for t in self.transitions]
        self._activity = np.array([self.tree.states[p].activity or Activity.IDLE for p in self.leaves], np.int8)
        self._final = np.array([self.tree.states[p].kind is Kind.FINAL for p in self.leaves])
        self._depth_max = max(s.depth for s in self.tree.states.values()) + 1
        self._plans: dict[tuple[int, ...], _Plan] = {}
        self._current: _Plan | None = None
        self._vt = np.zeros(batch, np.int64)  # per-vehicle ticks (compiled path)
        self._async = False

        n = batch
        self.values = np.zeros((N_SIGNALS, n))
        self.values[_I["tether_length"]] = self.tether_length_m
        self.values[_I["retry_budget"]] = mission.retry_budget
        rig_dt = getattr(rig, "dt_s", None)  # a fixed-rate rig (the sim) declares its tick
        if isinstance(rig, CompiledRig) and isinstance(rig_dt, float) and abs(rig_dt - self.dt_s) > 1e-12:
            raise EsmError(f"control_rate: the mission runs at {mission.control_rate:g} Hz but the rig steps at "
                           f"{1.0 / rig_dt:g} Hz (its profile's simulation.control_rate); set them equal")
        self.target = np.zeros((4, n))
        self.entered_at = np.zeros((n, self._depth_max))
        self.attempt_start = np.zeros(n)
        self.leaf = np.full(n, -1, np.int64)
        self.running = np.ones(n, bool)
        self.commands = Commands(activity=np.zeros(n, np.int8), setpoint=self.values[_SP],
                                 scoring=np.zeros(n, bool), running=self.running)
        self._events = {name: np.zeros(n, bool) for name in {t.event for t in self.transitions if t.event}}
        self._raised: list[str] = []
        self.records = [VehicleRecord(v) for v in range(n)]
        self.machine, self.models, self._hooks = borrow_machine(self.tree, self.transitions, n, self._on_enter,
                                                                self._on_exit)
        self.ticks = 0
        self.transitions_fired = 0
        self.observers = list(observers)
        self._sampled = [(obs, np.asarray(obs.vehicles, dtype=np.int64)) for obs in self.observers
                         if len(obs.vehicles)]
        if tick_vm is None:
            tick_vm = batch <= TICK_VM_MAX_BATCH and not isinstance(rig, CompiledRig)
        self._vm = self._tick_vm() if tick_vm else None

    def _tick_vm(self) -> _TickVM | None:
        """The compiled per-tick path (`tick_vm`), or None when the mission raises more events
        than an int64 has bits."""
        names = sorted(self._events)
        if len(names) > 62:
            return None
        bits = {name: 1 << k for k, name in enumerate(names)}
        plan = self._plan(tuple(range(len(self.leaves))))
        program = pack_program(plan.ids, plan.rank, plan.applies, self.transitions, self._guards,
                               self._owner_depth, bits)
        return _TickVM(plan.ids, program, bits, np.zeros(self.n, np.int64), np.full(self.n, -1, np.int64),
                       np.zeros(max(len(program.ops), 1)), np.ascontiguousarray(self._slew.ravel()))

    # -- lifecycle -------------------------------------------------------------------------------

    def start(self) -> None:
        for model in self.models:
            fire(self.machine, model, "start", self._hooks)
        for obs in self.observers:
            obs.on_start(self)

    def run(self, max_s: float | None = None, *, compiled: bool | None = None) -> list[VehicleRecord]:
        """Step until every vehicle is in a final state or `max_s` (default: the mission's).

        With a `CompiledRig` (the sim) and the simulated clock, the whole
        numeric tick runs compiled and Python sees only the ticks where something fires
        (`compiled=None` chooses it automatically; `False` forces the per-tick Python path)."""
        self.start()
        limit = max_s if max_s is not None else self.max_duration_s
        if compiled is None:
            compiled = isinstance(self.rig, CompiledRig) and isinstance(self.clock, SimClock)
        if compiled:
            self._run_compiled(limit)
        else:
            while self.running.any() and self.clock.now_s < limit:
                self.tick()
        self.finish()
        return self.records

    # -- compiled path -------------------------------------------------------------------------------

    CHUNK_TICKS = 2500

    def _run_compiled(self, limit_s: float) -> None:
        """Advance through the rig's compiled pipeline. Without sampling observers each vehicle
        runs on its own until its next transition or event (vehicles are independent between
        events, so the records equal lockstep's); with them, lockstep chunks feed the samples."""
        assert isinstance(self.clock, SimClock)
        rig = self.rig
        assert isinstance(rig, CompiledRig), "the compiled path needs a CompiledRig"
        sample_vehicles = np.unique(np.concatenate(
            [np.asarray(obs.vehicles, np.int64) for obs, _ in self._sampled] or [np.zeros(0, np.int64)]))
        pos = {int(v): j for j, v in enumerate(sample_vehicles)}
        views = [(obs, np.array([pos[int(v)] for v in idx], np.int64)) for obs, idx in self._sampled]
        lockstep = bool(views)
        n_truth = rig.truth.shape[0] if isinstance(rig, TruthRig) else 0
        chunk = self.CHUNK_TICKS if lockstep else 1
        samples = np.zeros((chunk, N_SIGNALS, len(sample_vehicles)))
        sample_truth = np.zeros((chunk, n_truth, len(sample_vehicles)))
        fired = np.full(self.n, -1, np.int64)
        slew = np.ascontiguousarray(self._slew.ravel())
        limit_ticks = math.floor(limit_s / self.dt_s + 1e-9)
        self._vt[:] = self.clock.ticks
        self._async = not lockstep
        # one program over every leaf: each vehicle follows its own leaf's precedence order, so the
        # packed program does not depend on which leaves are occupied (built once per engine)
        plan = self._plan(tuple(range(len(self.leaves))))
        program = self._program(plan, rig.event_bits)
        arrays = PipelineArrays(self.commands, self.values, self.target, slew, self.entered_at, self.attempt_start,
                                self.leaf, self._vt, fired, sample_vehicles, samples, sample_truth)
        while self.running.any() and self._vt[self.running].min() < limit_ticks:
            tick0 = self.clock.ticks
            ticks, events = rig.run_mission_ticks(arrays, program, limit_ticks, lockstep)
            self.clock.ticks = int(self._vt.max())
            self.ticks = self.clock.ticks
            if views:
                t_s = (tick0 + 1 + np.arange(ticks)) * self.dt_s
                for obs, cols in views:
                    obs.on_samples(self, t_s, samples[:ticks][:, :, cols],
                                   sample_truth[:ticks][:, :, cols] if n_truth else None)
            for ev in events:
                if ev.name not in self._declared_events:
                    self._undeclared(ev)
                self.records[ev.vehicle].events.append((self._now(ev.vehicle), ev.name))
            for vehicle in np.flatnonzero(fired >= 0).tolist():
                self._fire(vehicle, int(plan.ids[fired[vehicle]]), self._now(vehicle))

    def _now(self, vehicle: int) -> float:
        """Engine time of `vehicle` [s]: the batch clock, or its own in the independent mode."""
        return float(self._vt[vehicle]) * self.dt_s if self._async else self.clock.now_s

    def _program(self, plan: _Plan, event_bits: dict[str, int]) -> CompiledProgram:
        """Pack the plan's transitions for the compiled path (cached on the plan)."""
        if plan.program is None:
            plan.program = pack_program(plan.ids, plan.rank, plan.applies, self.transitions, self._guards,
                                        self._owner_depth, event_bits)
        return plan.program

    def finish(self) -> None:
        for v in np.flatnonzero(self.running).tolist():
            rec = self.records[v]
            if rec.attempts and rec.attempts[-1].outcome is None:
                self._close_attempt(v, Outcome.UNFINISHED, "max_duration")
            rec.end_s = self._now(v)
        for obs in self.observers:
            obs.on_finish(self)
        return_machine(self.tree, self.machine, self.models, self._hooks)

    # -- one tick --------------------------------------------------------------------------------

    def tick(self) -> None:
        events = self.rig.step(self.commands, self.values, self.dt_s)
        now = self.clock.tick()
        self.ticks += 1
        if self._vm is not None:
            self._tick_compiled(events, now)
            return
        v = self.values
        v[_I["t_mission"]] = now
        np.subtract(now, self.attempt_start, out=v[_I["t_attempt"]])
        self._slew_setpoints()
        np.subtract(v[_SP_POS], v[_POS], out=v[_ERR_POS])
        v[_I["err_yaw"]] = wrap_nearest_np(v[_I["yaw_sp"]] - v[_I["yaw"]])
        # sqrt(x^2 + y^2) rather than hypot: the compiled pipeline does the same, operation for operation
        en, ee = v[_I["err_n"]], v[_I["err_e"]]
        np.sqrt(en * en + ee * ee, out=v[_I["err_pos"]])
        for ev in events:
            if ev.name not in self._declared_events:
                self._undeclared(ev)
            self.records[ev.vehicle].events.append((now, ev.name))
            flags = self._events.get(ev.name)
            if flags is not None:
                flags[ev.vehicle] = True
                self._raised.append(ev.name)
        if self._sampled:
            truth = self._truth_rig.truth if self._truth_rig is not None else None
            t_s = np.array([now])
            for obs, idx in self._sampled:
                obs.on_samples(self, t_s, v[None, :, idx], None if truth is None else truth[None, :, idx])
        self._evaluate_and_fire(now)
        for name in self._raised:
            self._events[name][:] = False
        self._raised.clear()

    def _tick_compiled(self, events: list[RigEvent], now: float) -> None:
        """`tick` after the rig's step on the compiled path (`esm.engine.tickvm`): the same rows,
        records and firings as the numpy path, in the same order."""
        vm = self._vm
        assert vm is not None
        v = self.values
        tickvm.rows(v, self.target, vm.slew, self.attempt_start, now)
        raised = False
        for ev in events:
            if ev.name not in self._declared_events:
                self._undeclared(ev)
            self.records[ev.vehicle].events.append((now, ev.name))
            bit = vm.bits.get(ev.name)
            if bit is not None:
                vm.events[ev.vehicle] |= bit
                raised = True
        if self._sampled:
            truth = self._truth_rig.truth if self._truth_rig is not None else None
            t_s = np.array([now])
            for obs, idx in self._sampled:
                obs.on_samples(self, t_s, v[None, :, idx], None if truth is None else truth[None, :, idx])
        plan = self._plan()  # the occupied leaves' plan: the t_state clock the numpy path leaves
        p = vm.program
        if tickvm.first_holding(v, self.entered_at, self.leaf, self.running, vm.events, now,
                                plan.timed[-1][0] if plan.timed else -1, p.order, p.ops, p.args, p.starts,
                                p.depth, p.event_mask, p.fast, p.fast_n, vm.stack, vm.fired):
            for vehicle in np.flatnonzero(vm.fired >= 0).tolist():
                self._fire(vehicle, int(vm.ids[vm.fired[vehicle]]), now)
        if raised:
            vm.events[:] = 0

    def _undeclared(self, ev: RigEvent) -> None:
        from esm.errors import RigError

        raise RigError(f"raised event '{ev.name}' (vehicle {ev.vehicle}), which it does not declare in "
                       f"capabilities.events {sorted(self._declared_events)}", rig=type(self.rig).__name__)

    def _slew_setpoints(self) -> None:
        sp = self.values[_SP]
        step = np.subtract(self.target, sp, out=self._step)
        step[3] = wrap_nearest_np(step[3])
        np.minimum(step, self._slew, out=step)
        np.maximum(step, self._neg_slew, out=step)
        sp += step
        sp[3] = wrap_nearest_np(sp[3])

    def _plan(self, leaves: tuple[int, ...] | None = None) -> _Plan:
        """The plan for the occupied leaves (or for `leaves`); recomputed only after a vehicle
        changed leaf."""
        if leaves is None and self._current is not None:
            return self._current
        occupied = tuple(np.unique(self.leaf[self.running]).tolist()) if leaves is None else leaves
        plan = self._plans.get(occupied)
        if plan is None:
            rank = self._rank[list(occupied)] if occupied else self._rank[:0]
            ids = np.flatnonzero((rank < _BIG).any(0)) if occupied else np.zeros(0, np.int64)
            plain: list[tuple[int, Guard]] = []
            timed: dict[int, list[tuple[int, Guard]]] = {}
            events: list[tuple[int, str]] = []
            for local, g in enumerate(ids):
                tr, guard = self.transitions[g], self._guards[g]
                if tr.trigger is Trigger.ON:
                    events.append((local, tr.event or ""))
                    continue
                assert guard is not None
                if "t_state" in guard.signals:
                    timed.setdefault(self._owner_depth[g], []).append((local, guard))
                else:
                    plain.append((local, guard))
            full_rank = self._rank[:, ids]
            plan = _Plan(ids, len(occupied) == 1, full_rank < _BIG, full_rank, plain, sorted(timed.items()), events,
                         np.zeros((len(ids), self.n), bool))
            self._plans[occupied] = plan
        if leaves is None:
            self._current = plan
        return plan

    def _evaluate_and_fire(self, now: float) -> None:
        plan = self._plan()
        if not len(plan.ids):
            return
        v, held = self.values, plan.held
        for local, guard in plan.plain:
            held[local] = guard.evaluate(v)
        t_state = v[_I["t_state"]]
        for depth, guards in plan.timed:
            # +1 ns: `after: 10 s` fires on the tick where 10 s have passed despite float rounding
            np.subtract(now + 1e-9, self.entered_at[:, depth], out=t_state)
            for local, guard in guards:
                held[local] = guard.evaluate(v)
        for local, name in plan.events:
            held[local] = self._events[name]
        if plan.single:  # lockstep fast path: nothing to mask when all share one leaf
            if not held.any():
                return
            candidate = held.T & self.running[:, None]
        else:
            leaf = np.where(self.leaf >= 0, self.leaf, 0)
            candidate = held.T & plan.applies[leaf]
            candidate &= self.running[:, None]
            if not candidate.any():
                return
        leaf = np.where(self.leaf >= 0, self.leaf, 0)
        firing = np.flatnonzero(candidate.any(1))
        best = np.where(candidate[firing], plan.rank[leaf[firing]], _BIG).argmin(1)
        for vehicle, local in zip(firing.tolist(), best.tolist(), strict=True):
            self._fire(vehicle, int(plan.ids[local]), now)

    def _fire(self, vehicle: int, g: int, now: float) -> None:
        tr = self.transitions[g]
        if tr.record is not None:
            outcome = Outcome(tr.record.value)
            self._close_attempt(vehicle, outcome, tr.reason)
            if tr.trigger is Trigger.CRITERION and outcome is Outcome.TERMINATED:
                self._triage(vehicle, g, now)
        self.transitions_fired += 1
        fire(self.machine, self.models[vehicle], self._trigger_names[g], self._hooks)

    def _triage(self, vehicle: int, g: int, now: float) -> None:
        """Attach the triage of the criterion `g` that just fired to the closed attempt."""
        guard = self._guards[g]
        if guard is None:
            return
        t_state = now + 1e-9 - self.entered_at[vehicle, self._owner_depth[g]]
        tr = self._truth_rig
        found = triage(self.transitions[g].reason or "", guard, self.values, vehicle, t_state,
                       tr.truth if tr is not None else None, tr.truth_names if tr is not None else None)
        self.records[vehicle].attempts[-1].triage = found.as_dict()

    # -- callbacks from transitions -----------------------------------------------------------------

    def _on_enter(self, vehicle: int, path: str) -> None:
        now = self._now(vehicle)
        node = self.tree.states[path]
        self.records[vehicle].entered.append((now, path))
        for obs in self.observers:
            obs.on_enter(self, vehicle, path, now)
        self.entered_at[vehicle, node.depth] = now
        for action in node.entry:
            self._act(vehicle, action, now)
        if node.kind is not Kind.COMPOUND:
            leaf = self._leaf_id[path]
            self.leaf[vehicle] = leaf
            self._current = None
            self.commands.activity[vehicle] = self._activity[leaf]
            if self._final[leaf]:
                self.running[vehicle] = False
                self.records[vehicle].final_state = path
                self.records[vehicle].end_s = now

    def _on_exit(self, vehicle: int, path: str) -> None:
        for action in self.tree.states[path].exit:
            self._act(vehicle, action, self._now(vehicle))

    def _act(self, vehicle: int, action: Action, now: float) -> None:
        v = self.values
        if action.setpoint is not None:
            sp = action.setpoint
            if sp == "here":
                here = np.array([v[_I["n"], vehicle], v[_I["e"], vehicle], v[_I["h"], vehicle],
                                 v[_I["yaw"], vehicle]])
                self.target[:, vehicle] = here
                v[_SP, vehicle] = here
            elif sp == "start":
                self.target[:, vehicle] = self._first_waypoint
            elif sp == "takeoff":
                self.target[:, vehicle] = (v[_I["n"], vehicle], v[_I["e"], vehicle], self._first_waypoint[2],
                                           v[_I["yaw"], vehicle])
            elif isinstance(sp, Setpoint):
                self.target[:, vehicle] = (sp.n, sp.e, sp.h, math.remainder(sp.yaw, 2 * math.pi))
        elif action.score == "start":
            self.commands.scoring[vehicle] = True
            v[_I["scoring"], vehicle] = 1.0
            self.attempt_start[vehicle] = now
            self.records[vehicle].attempts.append(Attempt(start_s=now))
        elif action.score == "stop":
            attempt = self.records[vehicle].attempts[-1]
            if self.commands.scoring[vehicle] and attempt.scored:  # an erroneous attempt stays at 0
                self._score(vehicle, attempt)
            self.commands.scoring[vehicle] = False
            v[_I["scoring"], vehicle] = 0.0
        elif action.retries == "increment":
            v[_I["retries"], vehicle] += 1
        elif action.retries == "clear":
            v[_I["retries"], vehicle] = 0

    def _close_attempt(self, vehicle: int, outcome: Outcome, reason: str | None) -> None:
        now = self._now(vehicle)
        attempts = self.records[vehicle].attempts
        if not attempts or attempts[-1].outcome is not None:
            attempts.append(Attempt(start_s=now, scored=False))
        attempt = attempts[-1]
        attempt.end_s = now
        attempt.outcome = outcome
        attempt.reason = reason
        if outcome is Outcome.ERRONEOUS:
            attempt.scored = False
            attempt.fitness = 0.0
        elif self.commands.scoring[vehicle]:
            self._score(vehicle, attempt)
        bad = self._non_finite(vehicle, attempt)
        if bad:  # a NaN/inf never becomes a result: the rig faulted, the attempt is erroneous
            attempt.outcome, attempt.reason = Outcome.ERRONEOUS, f"rig_fault: non-finite {', '.join(bad[:4])}"
            attempt.scored, attempt.fitness, attempt.components = False, 0.0, None

    def _non_finite(self, vehicle: int, attempt: Attempt) -> list[str]:
        """Names of the vehicle's signals (and the attempt's fitness terms) that are NaN or inf."""
        col = self.values[:, vehicle]
        bad = [] if np.isfinite(col).all() else [_NAMES[int(i)] for i in np.flatnonzero(~np.isfinite(col))]
        if not math.isfinite(attempt.fitness) and "fitness" not in bad:
            bad.append("fitness")
        bad += [f"fitness term {k}" for k, x in (attempt.components or {}).items() if not math.isfinite(x)]
        return bad

    def _score(self, vehicle: int, attempt: Attempt) -> None:
        attempt.fitness = float(self.values[_I["fitness"], vehicle])
        if self._scored_rig is not None:
            attempt.components = self._scored_rig.fitness_components(vehicle)


def run_batch(loaded: LoadedMission, rig: Rig, batch: int, *, stage: str | None = None,
              seeds: Sequence[int] | None = None, clock: Clock | None = None,
              max_s: float | None = None, gains: np.ndarray | None = None,
              observers: Sequence[Observer] = (), context: RunContext | None = None) -> list[VehicleRecord]:
    """Connect `rig` for `batch` vehicles, run the mission stage to the end, close the rig.
    `context`: the experiment's run (its folder), handed to a `RunFolderRig` before `connect`.

    Order (the rig lifecycle of `esm.rigs.base`): connect -> preflight -> BatchEngine
    (configure_stage) -> [load(all, gains) -> reset(all), when `gains: (batch, G)` is given] ->
    run -> close. On every other way out — an exception, a rig failure, Ctrl-C (KeyboardInterrupt),
    SystemExit — `rig.abort()` runs before `close()` and the exception propagates. `clock` None:
    the rig's (`RealTimeClock` for a `capabilities.realtime` rig that is not `self_paced`, else
    `SimClock`)."""
    if batch > rig.capabilities.max_batch:
        from esm.errors import EsmError

        raise EsmError(f"batch of {batch} vehicles: this rig flies at most {rig.capabilities.max_batch} at once")
    if gains is not None:
        gains = np.asarray(gains, dtype=np.float64)
        if gains.shape != (batch, len(rig.gain_space)):
            raise ValueError(f"gains: expected shape ({batch}, {len(rig.gain_space)}) (the rig's gain space), "
                             f"got {gains.shape}")
    seeds_arr = np.asarray(seeds if seeds is not None else range(batch), dtype=np.int64)
    rate = loaded.mission.control_rate
    if isinstance(rig, RateRig) and abs(rig.dt_s * rate - 1.0) > 1e-9:  # the sim: substeps as needed
        try:
            rig.set_control_rate(rate)
        except ValueError as e:
            from esm.errors import EsmError

            raise EsmError(f"control_rate: {rate:g} Hz: {e}") from None
    ended = False
    try:
        if context is not None and isinstance(rig, RunFolderRig):
            rig.set_run_context(context)
        rig.connect(batch, seeds_arr)
        problems = rig.preflight()
        if problems:  # the vehicle is not ready: a rig failure (exit 3), not bad input
            from esm.errors import RigError

            raise RigError("preflight failed: " + "; ".join(problems), rig=getattr(rig, "name", ""))
        engine = BatchEngine(loaded, rig, batch, stage=stage, clock=clock, observers=observers)
        if gains is not None:
            vehicles = np.arange(batch)
            rig.load(vehicles, gains)
            rig.reset(vehicles)
        records = engine.run(max_s)
        ended = True
        return records
    finally:
        try:
            if not ended:
                rig.abort()
        finally:
            rig.close()
