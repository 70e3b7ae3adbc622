"""`railsim simulate`: run a scenario offline, as fast as the core runs."""

from __future__ import annotations

from pathlib import Path

from ..sim import ParameterError, load_scenario
from ..sinks import DeferredSignals, execute, open_sinks
from . import CommandError
from .numbers import integer
from .outputs import Output, add_overwrite_argument, check_outputs, commit, partial_path
from .progress import StepBar, wanted
from .run_end import report_end, write_failure, write_summary
from .view import add_scene_arguments, settings_from_args

MAX_WORKERS = 256


def register(sub) -> None:
    p = sub.add_parser("simulate", help="run a scenario offline (the paper's case by default)")
    p.add_argument("--scenario", type=Path, help="scenario YAML (default: msgs_config/scenarios/paper_2014.yaml)")
    p.add_argument("--from-recording", type=Path, metavar="FILE.mcap",
                   help="rerun the scenario stored in a railsim recording (--set still applies)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one scenario value, e.g. vehicle.speed_kmh=80 or 'wheel.flats=[]'")
    p.add_argument("--summary", type=Path, help="write the run's summary figures as JSON")
    p.add_argument("--mcap", type=Path, help="record every topic the node would publish to this MCAP file")
    p.add_argument("--rrd", type=Path, help="write the rerun 3D scene to this .rrd file")
    add_scene_arguments(p)  # --scale, --force-scale, --frame-every, --no-plots (for --rrd)
    add_overwrite_argument(p)
    p.add_argument("--progress", choices=["auto", "on", "off"], default="auto",
                   help="progress bar on stderr, also of --sweep (auto: when stderr is a terminal)")
    # wayside instruments and scenario sweeps (issue 5): railsim_node/instruments, commands/sweep.py
    p.add_argument("--instruments", type=Path, metavar="FILE",
                   help="wayside instruments (e.g. msgs_config/instruments.yaml): recorded with --mcap, "
                        "detector figures in the summary")
    p.add_argument("--instrument-set", dest="instrument_overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override one instruments value, e.g. defaults.rate_hz=25000 "
                                             "(implies the default instruments file without --instruments)")
    p.add_argument("--sweep", type=Path, metavar="FILE",
                   help="run a grid or list of scenarios (see msgs_config/sweeps/example.yaml)")
    p.add_argument("--out", type=Path, metavar="DIR", help="--sweep: output folder (default: sweeps/<name>)")
    p.add_argument("--workers", type=integer("--workers", low=0, high=MAX_WORKERS), default=0,
                   help="--sweep cases or a train passage's wagons on this many local processes "
                        "(default 0: every core; 1: in this process)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="--sweep or a train passage: run on this Dask distributed scheduler instead of local processes")
    p.add_argument("--coupled", action="store_true",
                   help="a train (train.layout=train) in one track window over solver.duration_s (the reference "
                        "model) instead of its whole passage decomposed into wagons")
    p.set_defaults(func=run)


def scenario_from_args(args):
    if getattr(args, "from_recording", None):
        if args.scenario:
            raise ParameterError("--scenario and --from-recording: give one of them")
        from ..recording.reader import scenario_from_recording
        return scenario_from_recording(args.from_recording, args.overrides)
    return load_scenario(args.scenario, args.overrides)


def instruments_from_args(args):
    """The InstrumentConfig of --instruments / --instrument-set, or None."""
    if not (getattr(args, "instruments", None) or getattr(args, "instrument_overrides", None)):
        return None
    from ..instruments import load_instruments
    return load_instruments(args.instruments, args.instrument_overrides)


def run(args) -> int:
    if args.sweep:
        from .sweep import run_sweep
        return run_sweep(args)
    scenario = scenario_from_args(args)
    from .passage_run import is_passage
    if is_passage(scenario, args):
        from .passage_run import run_passage
        return run_passage(args, scenario)
    steps = int(round(scenario.solver.duration_s / scenario.solver.dt_s))
    if steps < 1:
        raise CommandError(f"solver.duration_s: {scenario.solver.duration_s:g} s is less than one step of "
                           f"solver.dt_s = {scenario.solver.dt_s:g} s; allowed: [{scenario.solver.dt_s:g}, 1e7] s")
    outputs = [Output("--mcap", args.mcap), Output("--rrd", args.rrd), Output("--summary", args.summary)]
    inputs = [args.scenario, args.from_recording, args.instruments]
    check_outputs(outputs, inputs, overwrite=args.overwrite)  # before anything is opened or run
    from ..instruments import simulation_for
    sim, instruments = simulation_for(scenario, instruments_from_args(args))
    settings = settings_from_args(args) if args.rrd else None
    mcap, rrd = (partial_path(p) if p else None for p in (args.mcap, args.rrd))
    bar = StepBar(wanted(args.progress))
    # Signals wait for a safe point (between two blocks) from the first write to the last rename.
    with DeferredSignals() as stop:
        try:
            summary = execute(sim, open_sinks(sim, mcap=mcap, rrd=rrd, instruments=instruments,
                                              scene_settings=settings),
                              progress=bar, instruments=instruments, stop=stop)
        except OSError as exc:  # a full disk: the file so far stays as FILE.partial
            raise CommandError(write_failure(exc, args)) from None
        finally:
            bar.close()
        for partial, final in ((mcap, args.mcap), (rrd, args.rrd)):
            if final:  # whole: closed with its summary, also after a solver failure or a signal
                commit(partial, final)
        if args.summary:
            write_summary(summary, args.summary)
    return report_end(summary)
