"""`railsim simulate` of a train (`train.layout: train`): its whole passage over the wayside site.

The passage is decomposed into wheel groups (railsim_node.passage: one wagon each, simulated
independently over the time it influences the site, superposed into the site's signals); the
groups run in this process, on local processes (`--workers N`) or on a Dask scheduler
(`--scheduler`), through workers.py, and the result does not depend on where they ran.

What it writes, each as FILE.partial renamed to FILE only when the passage is whole:
`--mcap F.mcap` (sinks.PassageMcapSink: the site's topics, the detector, the scenario, the
ground truth, /clock), `--summary s.json` (every wheel's core and detector figures, the truth),
and the ground-truth CSV `F.truth.csv` beside the MCAP (beside the summary without one).

The passage runs from t = 0, the train at vehicle.start_position_m, until its last wheel has
left the site's influence: solver.duration_s is not used (the summary says so). A train needs a
site: without --instruments it is msgs_config/instruments.yaml's. `--coupled` runs the train in
one window over solver.duration_s instead (the reference model, as before issue 13).
"""

from __future__ import annotations

import time
from pathlib import Path

from ..instruments import load_instruments
from ..passage import Passage
from ..passage.prepare import PreparedPassage, prepare_passage
from ..sim import SimulationError
from ..sinks import DeferredSignals, PassageMcapSink
from . import CommandError
from .outputs import Output, check_outputs, commit, partial_path
from .progress import StepBar, wanted, write
from .run_end import report_end, write_failure, write_summary
from .workers import default_workers, ordered_map

DURATION_NOTE = ("solver.duration_s is not used by a train passage: it runs from t = 0 until the last wheel "
                 "has left the site's influence (--coupled runs the one-window train over solver.duration_s)")
TIME_KEYS = ("peak_contact_force_time_s",)  # per-wheel core figures that are times (a group's own clock)


def is_passage(scenario, args) -> bool:
    return scenario.train.layout == "train" and not getattr(args, "coupled", False)


def truth_path(mcap: Path | None, summary: Path | None) -> Path | None:
    """F.truth.csv beside F.mcap, else beside the summary s.json (s.truth.csv)."""
    base = mcap or summary
    return base.with_name(base.stem + ".truth.csv") if base else None


def passage_instruments(instruments: Path | None, overrides) -> tuple:
    """The passage's InstrumentConfig, and whether it is the default site (no --instruments)."""
    return load_instruments(instruments, overrides), instruments is None


def group_wheels(plan, result) -> list[dict]:
    """A group's per-wheel core figures in the train's numbering and the passage's time."""
    g = plan.groups[result.group]
    start_s = g.start_step * plan.scenario.solver.dt_s
    return [{**w, "wheel": g.wheels[w["wheel"]], "offset_m": float(g.wheel_offset_m[w["wheel"]]),
             **{k: w[k] + start_s for k in TIME_KEYS}} for w in result.wheels]


def group_record(plan, result) -> dict:
    g = plan.groups[result.group]
    return {"group": g.index, "wheels": [g.wheels[0], g.wheels[-1]], "start_step": g.start_step,
            "influence_m": g.influence_m, "steps": result.steps, "dofs": result.dofs,
            "wall_time_s": result.wall_time_s, "cpu_time_s": result.cpu_time_s}


class PassageRun:
    """One passage through its outputs: stream the groups, record, collect the figures."""

    def __init__(self, prepared: PreparedPassage, *, workers: int, scheduler: str | None):
        self.scenario = prepared.scenario
        self.config = prepared.config
        self.plan = prepared.plan
        self.passage = Passage(self.plan, self.config)
        self.truth = prepared.truth
        self.truth_text = prepared.truth_csv
        self.workers, self.scheduler = workers, scheduler
        self.wheels: list[dict] = []
        self.groups: list[dict] = []
        self.end_s = 0.0
        self.wall_time_s = 0.0
        self.sink: PassageMcapSink | None = None  # the recording, once the first group is in

    @property
    def where(self) -> str:
        if self.scheduler:
            return f"the Dask scheduler {self.scheduler}"
        n = min(self.workers, len(self.plan.groups))
        return "this process" if n <= 1 else f"{n} local worker processes"

    def stream(self, mcap: Path | None = None, progress=None, stop=None) -> SimulationError | None:
        """Run every group (until `stop` turns true); the MCAP sink, if any, is left open in
        `self.sink` (close it when the run is whole, abandon it otherwise). A group's solver
        failure is returned, anything else raised."""
        self.sink = None
        started = time.perf_counter()
        dt = self.scenario.solver.dt_s
        try:
            with ordered_map(self.workers, self.scheduler, len(self.plan.groups)) as map_:
                stream = self.passage.stream(map=map_)
                try:
                    for block, readings, result in stream:
                        if mcap is not None and self.sink is None:
                            self.sink = PassageMcapSink(mcap, self.scenario, self.passage.instrument_set,
                                                        self.truth_text)
                        if self.sink is not None:
                            self.sink.write(block, readings)
                        if len(block.probe_time_s):
                            self.end_s = float(block.probe_time_s[-1])
                        self.wheels += group_wheels(self.plan, result)
                        self.groups.append(group_record(self.plan, result))
                        if progress is not None:
                            progress(int(round(self.end_s / dt)), self.plan.end_step)
                        if stop:
                            break
                finally:
                    stream.close()
        except SimulationError as exc:
            return exc  # named by Passage.stream: the group, its wheels, the passage time
        except BaseException:
            if self.sink is not None:
                self.sink.abandon()  # left as FILE.partial: never a file that looks whole
            raise
        finally:
            self.wall_time_s = time.perf_counter() - started
        return None

    def finish(self, failure: SimulationError | None, partial: Path | None, final: Path | None,
               truth_file: Path | None) -> None:
        """A whole passage's recording gets its name and its truth CSV is written; after a solver
        failure the recording stays FILE.partial and no truth is written."""
        if self.sink is not None:
            if failure is not None:
                self.sink.abandon()
            else:
                self.sink.close()
                commit(partial, final)
        if failure is None and truth_file is not None:
            tmp = partial_path(truth_file)
            tmp.write_text(self.truth_text)
            commit(tmp, truth_file)

    def summary(self, failure: SimulationError | None = None, stop=None) -> dict:
        dt = self.scenario.solver.dt_s
        plan = self.plan
        wheels = sorted(self.wheels, key=lambda w: w["wheel"])
        group_wall = sum(g["wall_time_s"] for g in self.groups)
        out = {"scenario": self.scenario.name, "mode": "passage", "dt_s": dt,
               "sim_time_s": self.end_s, "steps": int(round(self.end_s / dt)),
               "wall_time_s": self.wall_time_s,
               "real_time_factor": self.end_s / self.wall_time_s if self.wall_time_s > 0 else 0.0,
               "group_wall_time_s": group_wall, "n_wheels": plan.n_wheels, "n_groups": len(plan.groups),
               "where": self.where,
               "passage": {"end_s": plan.end_step * dt, "influence_m": plan.influence_m,
                           "site_m": list(plan.site_m), "groups_run": len(self.groups),
                           "solver_duration_s": DURATION_NOTE}}
        if wheels:
            lead = wheels[0]
            out.update({k: v for k, v in lead.items() if k not in ("wheel", "offset_m")})
        out["wheels"] = wheels
        out["groups"] = self.groups
        if hasattr(self.passage, "instrument_set"):
            out["instruments"] = self.passage.instrument_set.summary()
        out["truth"] = self.truth
        if failure is not None:
            out["error"] = str(failure)
            out["failed_at_s"] = failure.time_s
        if stop:
            out["interrupted"] = int(stop.received) if getattr(stop, "received", None) is not None else True
        return out


def run_passage(args, scenario) -> int:
    if args.rrd:
        raise CommandError("--rrd: a train passage runs its wagons in separate windows and has no one 3D scene; "
                           "give --coupled for the one-window run and its scene")
    config, default_site = passage_instruments(args.instruments, args.instrument_overrides)
    truth_file = truth_path(args.mcap, args.summary)
    outputs = [Output("--mcap", args.mcap), Output("--summary", args.summary),
               Output("ground truth (beside --mcap or --summary)", truth_file)]
    check_outputs(outputs, [args.scenario, args.from_recording, args.instruments], overwrite=args.overwrite)
    run = PassageRun(prepare_passage(scenario, config), workers=args.workers or default_workers(),
                     scheduler=args.scheduler)
    if default_site:
        write("train passage: no --instruments given: the default site, msgs_config/instruments.yaml")
    write(f"train passage {scenario.name}: {run.plan.n_wheels} wheels in {len(run.plan.groups)} groups, "
          f"{run.plan.end_step * scenario.solver.dt_s:.3f} s of passage, on {run.where}")
    mcap = partial_path(args.mcap) if args.mcap else None
    bar = StepBar(wanted(args.progress))
    with DeferredSignals() as stop:
        try:
            failure = run.stream(mcap, progress=bar, stop=stop)
        except OSError as exc:  # a full disk: the recording so far stays FILE.partial
            raise CommandError(write_failure(exc, args)) from None
        finally:
            bar.close()
        summary = run.summary(failure, stop)
        run.finish(failure, mcap, args.mcap, truth_file)
        if args.summary:
            write_summary(summary, args.summary)
    left = f"the recording so far is {mcap}" if mcap and mcap.exists() else "nothing recorded"
    # a passage that cannot be computed is refused as bad input is (issue 13): exit code 2
    return report_end(summary, f"no ground truth written, {left}", "the outputs hold the passage up to there",
                      failed_code=2)


def run_passage_case(scenario, config, recording: Path | None) -> dict:
    """One passage in this process, a sweep's case: its recording (and the truth CSV beside it)
    written whole or left as `<stem>.partial.mcap`; its summary."""
    if config is None:
        config = load_instruments(None)
    run = PassageRun(prepare_passage(scenario, config), workers=1, scheduler=None)
    partial = recording.with_name(recording.stem + ".partial.mcap") if recording else None
    failure = run.stream(partial)
    run.finish(failure, partial, recording, truth_path(recording, None))
    return run.summary(failure)
