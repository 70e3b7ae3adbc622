"""A train's passage over a wayside site: wheel groups simulated independently, superposed.

    plan = plan_passage(scenario, probes_for(config, scenario), config.probe_every)
    result = Passage(plan, config).run(map=executor.map)   # or the builtin map (serial)
    result.readings["crib_4"].channel("load"), result.detector_wheels

The track is linear: the probes (linear read-outs of the track's u, v, a) of the whole train are
the sum of each group's, where each group's simulation includes its own static load (it starts in
the static equilibrium of its own wheels, and the probes read displacements from the unloaded
track, as in the coupled model). The sum is formed on the passage's sample grid (group sample j
is passage sample j + start_step / probe_every) and streamed: groups come back in train order,
and once group g has been added everything before the earliest start of the groups after it is
final (`_earliest_starts`; with influence lengths of their own, groups need not start in train
order). The instrument chain (filters, noise, detector) runs once on the summed probes, as it
would on the coupled model's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from ..instruments.config import InstrumentConfig
from ..instruments.instrument_set import InstrumentSet, Reading, instrumented_simulation, probes_for
from ..sim import Scenario, Simulation, SimulationError
from ..sim.probes import Probe
from .plan import PassagePlan, WheelGroup

CHUNK_STEPS = 20000


@dataclass(frozen=True)
class GroupTask:
    """What a worker needs to run one group (picklable: local processes, Dask)."""

    group: int
    scenario: Scenario
    probes: tuple[Probe, ...]
    probe_every: int
    n_steps: int
    probe_wheels: tuple[int, ...] | None = None  # the core's wheels in the scenario (None: all)
    window_phase_m: float = 0.0  # Simulation(window_phase_m=...)


@dataclass(frozen=True)
class GroupResult:
    group: int
    probe_values: np.ndarray  # (samples, probes) at the group's steps probe_every, ...: the core's share
    wheels: list[dict]  # Simulation.summary()["wheels"] of the core's wheels, numbered 0.. in the core
    dofs: int
    steps: int
    wall_time_s: float
    cpu_time_s: float = 0.0  # of the process that ran it, over run_group


def run_group(task: GroupTask) -> GroupResult:
    """Simulate one group over its steps; its core's share of the probe values in sample order."""
    started = time.process_time()
    sim = Simulation(task.scenario, probes=task.probes, probe_every=task.probe_every, probe_wheels=task.probe_wheels,
                     window_phase_m=task.window_phase_m)
    parts = []
    while sim.steps < task.n_steps:
        parts.append(sim.step(min(CHUNK_STEPS, task.n_steps - sim.steps)).probe_values)
    values = np.concatenate(parts) if parts else np.zeros((0, len(task.probes)))
    summary = sim.summary()
    core = range(sim.n_wheels) if task.probe_wheels is None else task.probe_wheels
    wheels = [{**summary["wheels"][j], "wheel": i} for i, j in enumerate(core)]
    return GroupResult(task.group, values, wheels, summary["dofs"], summary["steps"], sim.wall_time_s,
                       time.process_time() - started)


@dataclass(frozen=True)
class TrainView:
    """What the instrument set and its detector read of a simulation, for the whole train."""

    scenario: Scenario
    probes: tuple[Probe, ...]
    probe_every: int
    dt_s: float
    wheel_offset_m: np.ndarray
    static_wheel_load_n: np.ndarray


@dataclass(frozen=True)
class ProbeBlock:
    """Summed probe samples of a stretch of the passage (what InstrumentSet.process reads)."""

    probe_time_s: np.ndarray
    probe_values: np.ndarray


@dataclass
class PassageResult:
    """The site's signals over the passage and the detector's figures per wheel."""

    probe_time_s: np.ndarray
    probe_values: np.ndarray  # (samples, probes), summed over the groups
    readings: dict[str, Reading]
    detector_wheels: list[dict]  # InstrumentSet.summary()["wheels"], train numbering
    core_wheels: list[dict] = field(default_factory=list)  # each group's per-wheel core figures, train numbering
    groups: list[dict] = field(default_factory=list)  # per group: wheels, start_step, steps, dofs, wall_time_s
    wheel_angle_rad: dict[int, np.ndarray] = field(default_factory=dict)  # run_coupled: at the asked steps


def _concatenate(readings: list[dict[str, Reading]]) -> dict[str, Reading]:
    out = {}
    for name, first in readings[0].items():
        parts = [r[name] for r in readings]
        out[name] = Reading(name, np.concatenate([p.time_s for p in parts]),
                            np.concatenate([p.values for p in parts]), first.channels, first.units)
    return out


class _Accumulator:
    """The passage's summed probe samples from sample `base` on, handed out once final."""

    def __init__(self, n_probes: int, dt_probe_s: float):
        self.base = 1  # passage sample n is at step n * probe_every (step 0 is not sampled)
        self.values = np.zeros((0, n_probes))
        self.peak_samples = 0  # the most samples held at once (memory: flat in the train's length)
        self._dt = dt_probe_s

    def _cover(self, last_sample: int) -> None:
        missing = last_sample - self.base + 1 - self.values.shape[0]
        if missing > 0:  # zeros: a stretch no group has reached yet is unloaded track
            self.values = np.concatenate([self.values, np.zeros((missing, self.values.shape[1]))])
            self.peak_samples = max(self.peak_samples, self.values.shape[0])

    def add(self, first_sample: int, values: np.ndarray) -> None:
        lo = first_sample - self.base
        self._cover(first_sample + values.shape[0] - 1)
        self.values[lo:lo + values.shape[0]] += values

    def take(self, last_sample: int) -> ProbeBlock:
        """Samples base .. last_sample, which are final, out of the buffer."""
        self._cover(last_sample)
        k = max(0, last_sample - self.base + 1)
        n = self.base + np.arange(k)
        block = ProbeBlock(n * self._dt, self.values[:k].copy())
        self.values = self.values[k:]
        self.base += k
        return block


class Passage:
    """Run the groups of a plan and superpose them into the site's signals. Each `stream` starts
    afresh: its `instrument_set` (the detector's figures so far) and `accumulator` (the summed
    samples not yet final) are the running passage's."""

    def __init__(self, plan: PassagePlan, config: InstrumentConfig):
        sc = plan.scenario
        self.plan = plan
        self.config = config
        self.probes = probes_for(config, sc)
        self._view = TrainView(sc, self.probes, config.probe_every, sc.solver.dt_s, plan.wheel_offset_m,
                               plan.static_wheel_load_n)

    def tasks(self) -> list[GroupTask]:
        return [GroupTask(g.index, g.scenario, self.probes, self.config.probe_every, g.n_steps, g.probe_wheels,
                          g.window_phase_m) for g in self.plan.groups]

    def stream(self, map: Callable = map) -> Iterator[tuple[ProbeBlock, dict[str, Reading], GroupResult]]:
        """Per group, in train order: the passage's newly final probe samples, their instrument
        readings (the detector is fed), and the group's result. `map(run_group, tasks)` must
        return results in task order (builtins.map, Executor.map, a Dask client's gather)."""
        iset = self.instrument_set = InstrumentSet(self.config, self._view)
        every = self.config.probe_every
        acc = self.accumulator = _Accumulator(len(self.probes), every * self._view.dt_s)
        earliest = _earliest_starts(self.plan)
        results = map(run_group, self.tasks())
        for g in self.plan.groups:
            try:
                result = next(results)
            except SimulationError as exc:  # results come in task order: this group's
                raise _group_failure(g, exc, self._view.dt_s) from None
            before = acc.take(earliest[g.index] // every)  # final: only the train's head before the first group
            acc.add(g.start_step // every + 1, result.probe_values)
            after = acc.take(earliest[g.index + 1] // every)
            block = ProbeBlock(np.concatenate([before.probe_time_s, after.probe_time_s]),
                               np.concatenate([before.probe_values, after.probe_values]))
            yield block, iset.process(block), result

    def run(self, map: Callable = map) -> PassageResult:
        """The whole passage in memory (for checks and plots; `stream` keeps memory flat)."""
        blocks, readings, core, groups = [], [], [], []
        for block, reading, result in self.stream(map):
            g = self.plan.groups[result.group]
            blocks.append(block)
            readings.append(reading)
            core += [{**w, "wheel": g.wheels[w["wheel"]], "offset_m": float(g.wheel_offset_m[w["wheel"]])}
                     for w in result.wheels]
            groups.append(_group_record(g, result))
        return PassageResult(np.concatenate([b.probe_time_s for b in blocks]),
                             np.concatenate([b.probe_values for b in blocks]), _concatenate(readings),
                             self.instrument_set.summary()["wheels"], core, groups)


def _group_failure(g: WheelGroup, exc: SimulationError, dt_s: float) -> SimulationError:
    """A group's solver failure, named: the group, its wheels (train numbering) and the passage's
    time of its last good step."""
    return SimulationError(f"wheel group {g.index} (wheels {g.wheels[0]}-{g.wheels[-1]}) failed "
                           f"{exc.time_s:.7f} s into its run: {exc}", exc.block, g.start_step * dt_s + exc.time_s)


def _earliest_starts(plan: PassagePlan) -> list[int]:
    """Per group g, the earliest start of groups g, g + 1, ... (and the passage's end after the
    last): once the groups before g are in, the passage is final up to it. Not simply group g's
    start: a group's start depends on its influence length, so a flat group (55 m) starts before
    the round ones (6.1 m) up to two wagons ahead of it."""
    earliest = [plan.end_step]
    for g in reversed(plan.groups):
        earliest.append(min(earliest[-1], g.start_step))
    return earliest[::-1]


def _group_record(g: WheelGroup, result: GroupResult) -> dict:
    return {"group": g.index, "wheels": list(g.wheels), "simulated_wheels": list(g.simulated_wheels),
            "start_step": g.start_step, "influence_m": g.influence_m, "steps": result.steps, "dofs": result.dofs,
            "wall_time_s": result.wall_time_s, "cpu_time_s": result.cpu_time_s}


def run_coupled(scenario: Scenario, config: InstrumentConfig, end_step: int, chunk_steps: int = CHUNK_STEPS,
                angle_steps: tuple[int, ...] = ()) -> PassageResult:
    """The reference: the whole train in one window (today's model) over the same steps; with
    `angle_steps`, the wheels' angles at those steps too (to start groups in the coupled phase)."""
    sim, iset = instrumented_simulation(scenario, config)
    blocks, readings, angles = [], [], {}
    stops = sorted(s for s in set(angle_steps) if 0 <= s <= end_step)
    while sim.steps < end_step:
        if stops and stops[0] == sim.steps:
            angles[stops.pop(0)] = sim.track_state().wheel_angle_rad
        block = sim.step(min(chunk_steps, end_step - sim.steps, *(s - sim.steps for s in stops[:1])))
        blocks.append(ProbeBlock(block.probe_time_s, block.probe_values))
        readings.append(iset.process(block))
    summary = sim.summary()
    return PassageResult(np.concatenate([b.probe_time_s for b in blocks]),
                         np.concatenate([b.probe_values for b in blocks]), _concatenate(readings),
                         iset.summary()["wheels"], summary["wheels"],
                         [{"group": 0, "wheels": list(range(sim.n_wheels)), "start_step": 0,
                           "steps": summary["steps"], "dofs": summary["dofs"], "wall_time_s": sim.wall_time_s}],
                         angles)


def compare(passage: PassageResult, coupled: PassageResult) -> dict:
    """Largest difference of every instrument channel over the passage, relative to the coupled
    model's peak of that channel; each wheel's detector peak load, relative difference."""
    signals = {}
    for name, ref in coupled.readings.items():
        got = passage.readings[name]
        n = min(ref.time_s.size, got.time_s.size)
        if not np.allclose(ref.time_s[:n], got.time_s[:n], rtol=0, atol=1e-9):
            raise ValueError(f"{name}: the passage and the coupled model are not on one time grid")
        for c, channel in enumerate(ref.channels):
            peak = float(np.abs(ref.values[:n, c]).max())
            diff = np.abs(got.values[:n, c] - ref.values[:n, c])
            i = int(np.argmax(diff))
            signals[f"{name}.{channel}"] = {"peak": peak, "max_difference": float(diff[i]),
                                            "relative": float(diff[i] / peak) if peak else 0.0,
                                            "at_s": float(ref.time_s[i])}
    wheels = []
    for ref, got in zip(coupled.detector_wheels, passage.detector_wheels):
        a, b = ref["peak_load_n"], got["peak_load_n"]
        rel = None if a is None or b is None else (b - a) / a
        wheels.append({"wheel": ref["wheel"], "coupled_peak_load_n": a, "passage_peak_load_n": b, "relative": rel,
                       "coupled_bridge": ref["peak_bridge"], "passage_bridge": got["peak_bridge"]})
    return {"signals": signals, "wheels": wheels}

