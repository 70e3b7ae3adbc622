"""`railsim simulate`: run a scenario offline, as fast as the core runs."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..sim import ParameterError, Simulation, SimulationError, load_scenario
from ..sinks import Sink

CHUNK_STEPS = 20000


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
    p.add_argument("--progress", choices=["auto", "on", "off"], default="auto",
                   help="progress bar on stderr (auto: when stderr is a terminal)")
    p.set_defaults(func=run)


def open_sinks(args, sim: Simulation) -> list[Sink]:
    sinks: list[Sink] = []
    if args.mcap:
        from ..recording.mcap_sink import McapSink
        sinks.append(McapSink(args.mcap, sim))
    if args.rrd:
        from ..viz.rerun_sink import RerunSink
        sinks.append(RerunSink(args.rrd, sim))
    return sinks


class _Progress:
    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.started = time.perf_counter()

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        width = 30
        done = int(width * fraction)
        elapsed = time.perf_counter() - self.started
        eta = elapsed * (1 - fraction) / fraction if fraction > 0 else 0.0
        sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {100 * fraction:5.1f}%  "
                         f"elapsed {elapsed:6.1f} s  left {eta:6.1f} s")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def scenario_from_args(args):
    if getattr(args, "from_recording", None):
        if args.scenario:
            raise ParameterError("--scenario and --from-recording: give one of them")
        from ..recording.reader import scenario_from_recording
        return scenario_from_recording(args.from_recording, args.overrides)
    return load_scenario(args.scenario, args.overrides)


def run(args) -> int:
    scenario = scenario_from_args(args)
    sim = Simulation(scenario)
    progress = _Progress(args.progress == "on" or (args.progress == "auto" and sys.stderr.isatty()))
    total = int(round(scenario.solver.duration_s / sim.dt_s))
    sinks = open_sinks(args, sim)
    failure = None
    try:
        while sim.steps < total:
            block = sim.step(min(CHUNK_STEPS, total - sim.steps))
            for sink in sinks:
                sink.write(block)
            progress(sim.steps / total)
    except SimulationError as exc:
        failure = exc
    finally:
        for sink in sinks:
            sink.close()
    summary = sim.summary()
    if failure is not None:
        summary["error"] = str(failure)
    if args.summary:
        args.summary.parent.mkdir(parents=True, exist_ok=True)
        args.summary.write_text(json.dumps(summary, indent=2) + "\n")
    print(format_summary(summary))
    if failure is not None:
        print(f"railsim simulate: error: {failure}", file=sys.stderr)
        return 1
    return 0


def format_summary(s: dict) -> str:
    return "\n".join([
        f"scenario {s['scenario']}: {s['sim_time_s']:.4f} s simulated in {s['wall_time_s']:.2f} s "
        f"(real-time factor {s['real_time_factor']:.3f}, {s['steps']} steps of {s['dt_s']:g} s)",
        f"  static wheel load      {s['static_wheel_load_n'] / 1e3:9.2f} kN",
        f"  peak contact force     {s['peak_contact_force_n'] / 1e3:9.2f} kN at {s['peak_contact_force_time_s']:.5f} s",
        f"  longest contact loss   {s['longest_contact_loss_s'] * 1e3:9.3f} ms",
        f"  peak sleeper accel.    {s['peak_sleeper_acceleration_g']:9.1f} g",
        f"  rail deflection        {s['static_rail_deflection_m'] * 1e3:9.3f} mm static, "
        f"{s['peak_rail_deflection_m'] * 1e3:.3f} mm peak",
    ])
