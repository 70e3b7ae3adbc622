"""Cost of whole trains and of the wayside instruments (run by hand).

    .venv/bin/python benchmarks/bench_instruments.py [--steps 3000] [--repeat 3] [--json out.json]

Per layout (single wheel, four-axle wagon, train of two wagons) at dt = 1e-5 s: microseconds per
core step without probes, with the instruments' probes (msgs_config/instruments.yaml: 13 probes),
the instrument processing (filters, decimation, detector) and the instrument messages of the
MCAP recording (build + serialize + write), all per core step. Wall and process CPU time are
both given; the minimum over --repeat runs is kept (on a loaded machine the CPU time is the
steadier figure). Also the sim time a whole wagon / train needs to pass the default site.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from railsim_node.instruments import instrumented_simulation, load_instruments
from railsim_node.sim import Simulation, load_scenario

LAYOUTS = {"single": [], "wagon": ["train.layout=wagon"], "train2": ["train.layout=train", "train.wagons=2"]}
BASE = ["solver.dt_s=1e-5", "wheel.flats=[]"]


def _timed(fn, steps: int, repeat: int) -> tuple[float, float]:
    """min over repeats of (wall, cpu) microseconds per step of fn(steps)."""
    best_wall = best_cpu = float("inf")
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn(steps)
        best_wall = min(best_wall, (time.perf_counter() - w0) / steps * 1e6)
        best_cpu = min(best_cpu, (time.process_time() - c0) / steps * 1e6)
    return best_wall, best_cpu


def bench_layout(name: str, steps: int, repeat: int) -> dict:
    sc = load_scenario(None, BASE + LAYOUTS[name])
    plain = Simulation(sc)
    plain.step(200)  # kernel loaded
    core = _timed(plain.step, steps, repeat)
    cfg = load_instruments(None)
    sim, iset = instrumented_simulation(sc, cfg)
    sim.step(200)
    probed = _timed(sim.step, steps, repeat)
    blocks = [sim.step(steps) for _ in range(repeat)]
    best = [float("inf")] * 4
    from railsim_node.recording.writer import Recorder
    from railsim_node.ros.instrument_messages import InstrumentMessages
    with tempfile.TemporaryDirectory() as d:
        for b in blocks:
            iset.reset()
            c0 = time.process_time()
            iset.process(b)
            best[0] = min(best[0], (time.process_time() - c0) / steps * 1e6)
            msgs_builder = InstrumentMessages(iset)
            c0 = time.process_time()
            msgs = msgs_builder.messages(b)
            best[1] = min(best[1], (time.process_time() - c0) / steps * 1e6)
            rec = Recorder(Path(d) / "bench.mcap", msgs_builder.topic_types(), None, None)
            c0 = time.process_time()
            for topic, data, stamp in msgs:
                rec.write(topic, data, stamp)
            rec.close()
            best[2] = min(best[2], (time.process_time() - c0) / steps * 1e6)
    speed = sc.vehicle.speed_m_s
    site_end = max(i.crib + 1 for i in cfg.instruments if i.kind == "shear_bridge") * sc.track.sleeper_spacing_m
    pass_s = (site_end - sc.vehicle.start_position_m - float(sim.wheel_offset_m.min())) / speed
    return {"layout": name, "wheels": sim.n_wheels, "dofs": int(sim.system.n_dofs),
            "core_us_per_step_wall": core[0], "core_us_per_step_cpu": core[1],
            "with_probes_us_per_step_wall": probed[0], "with_probes_us_per_step_cpu": probed[1],
            "instrument_processing_us_per_step_cpu": best[0], "instrument_messages_us_per_step_cpu": best[1],
            "instrument_recording_us_per_step_cpu": best[2],
            "site_passage_sim_s": pass_s, "site_passage_wall_s_estimate": pass_s / sim.dt_s * probed[0] * 1e-6}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = [bench_layout(name, args.steps, args.repeat) for name in LAYOUTS]
    print(f"{'layout':8} {'wheels':>6} {'dofs':>6} {'core us/step':>18} {'+probes us/step':>18} "
          f"{'instr. proc':>11} {'msgs':>6} {'record':>7} {'pass sim s':>10} {'pass wall s':>11}")
    print(f"{'':8} {'':>6} {'':>6} {'wall / cpu':>18} {'wall / cpu':>18} {'cpu':>11} {'cpu':>6} {'cpu':>7}")
    for r in rows:
        print(f"{r['layout']:8} {r['wheels']:6d} {r['dofs']:6d} "
              f"{r['core_us_per_step_wall']:8.1f} / {r['core_us_per_step_cpu']:7.1f} "
              f"{r['with_probes_us_per_step_wall']:8.1f} / {r['with_probes_us_per_step_cpu']:7.1f} "
              f"{r['instrument_processing_us_per_step_cpu']:11.2f} {r['instrument_messages_us_per_step_cpu']:6.2f} "
              f"{r['instrument_recording_us_per_step_cpu']:7.2f} {r['site_passage_sim_s']:10.3f} "
              f"{r['site_passage_wall_s_estimate']:11.1f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
