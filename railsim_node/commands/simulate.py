"""`railsim simulate`: run a scenario offline, as fast as the core runs."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..sim import ParameterError, load_scenario
from ..sinks import DeferredSignals, execute, open_sinks
from . import CommandError
from .numbers import integer
from .outputs import Output, add_overwrite_argument, check_outputs, commit, partial_path
from .progress import StepBar, wanted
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
            raise CommandError(_write_failure(exc, args)) from None
        finally:
            bar.close()
        for partial, final in ((mcap, args.mcap), (rrd, args.rrd)):
            if final:  # whole: closed with its summary, also after a solver failure or a signal
                commit(partial, final)
        if args.summary:
            _write_summary(summary, args.summary)
    return report_end(summary)


def report_end(summary: dict, failed_note: str = "the outputs hold the run up to there",
               interrupted_note: str = "the outputs hold the run up to there") -> int:
    """Print the summary, and one line on stderr after a solver failure or a signal; the exit code."""
    print(format_summary(summary))
    if "error" in summary:
        print(f"railsim simulate: error: {summary['error']} (at sim time {summary['failed_at_s']:.6f} s; "
              f"{failed_note})", file=sys.stderr)
        return 1
    if "interrupted" in summary:
        print(f"railsim simulate: interrupted at sim time {summary['sim_time_s']:.6f} s; {interrupted_note}",
              file=sys.stderr)
        return 130
    return 0


def _write_summary(summary: dict, path: Path) -> None:
    """The summary JSON; says "status": "failed" (with "error" and "failed_at_s") after a solver
    failure, "interrupted" after a signal, else "complete"."""
    status = "failed" if "error" in summary else "interrupted" if "interrupted" in summary else "complete"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    tmp.write_text(json.dumps({"status": status, **summary}, indent=2) + "\n")
    commit(tmp, path)


def _write_failure(exc: OSError, args) -> str:
    """One line: the file that could not be written, why, and what is left of it."""
    name = Path(exc.filename) if exc.filename else None
    option = next((o for o, p in (("--mcap", args.mcap), ("--rrd", args.rrd))
                   if p and name in (p, partial_path(p))), "output")
    left = f"; what was written is in {name}" if name and name.exists() else ""
    if left and option == "--mcap":
        left += f" (`railsim recover {name} -o {args.mcap}` completes it)"
    return f"{option} {name or ''}: {exc.strerror or exc}{left}"


def format_summary(s: dict) -> str:
    if s.get("mode") == "passage":
        from .passage_run import format_passage_lines
        lines = format_passage_lines(s)
    else:
        lines = _core_lines(s)
    if "instruments" in s:
        from ..instruments.report import detector_lines
        lines += detector_lines(s["instruments"])
    return "\n".join(lines)


def _core_lines(s: dict) -> list[str]:
    return [
        f"scenario {s['scenario']}: {s['sim_time_s']:.4f} s simulated in {s['wall_time_s']:.2f} s "
        f"(real-time factor {s['real_time_factor']:.3f}, {s['steps']} steps of {s['dt_s']:g} s)",
        f"  static wheel load      {s['static_wheel_load_n'] / 1e3:9.2f} kN",
        f"  peak contact force     {s['peak_contact_force_n'] / 1e3:9.2f} kN at {s['peak_contact_force_time_s']:.5f} s",
        f"  longest contact loss   {s['longest_contact_loss_s'] * 1e3:9.3f} ms",
        f"  peak sleeper accel.    {s['peak_sleeper_acceleration_g']:9.1f} g",
        f"  rail deflection        {s['static_rail_deflection_m'] * 1e3:9.3f} mm static, "
        f"{s['peak_rail_deflection_m'] * 1e3:.3f} mm peak",
    ]
