"""The decomposed passage (railsim_node.passage) against the coupled train (one window).

    .venv/bin/python benchmarks/validation/passage_check.py [--wagons 3 1] [--friction 0.0 0.3] [--workers 2]
    .venv/bin/python benchmarks/validation/passage_check.py --wagons 4 --friction 0 --flats first-wagon

Trains of 1, 3 (and, if asked, 10) wagons at 100 km/h, dt 1e-5, over the default instrument site,
with 60 mm sharp flats on several wheels, among them the last wheel of wagon 0 and the first of
wagon 1 (neighbouring bogies of two coupled wagons, 3.42 m apart), each timed to hit inside the
site (`--flats several`); `--flats first-wagon` puts them on wheels 1 and 3 of wagon 0 only, so
the wagons beyond its context are round groups, run over the static decay's influence length
(6.1 m) while the groups holding a flat run over the impacts' (55 m). The coupled model starts
3.5 m (more than a flat's revolution) before the first group, whose core's leading wheel enters
the impacts' influence length L before the site, and runs to the passage's end; both models get
a window that reaches L + 3.5 m + the site's length ahead of and behind the wheels (the round
groups too: the scenario's window suffices for them). Criteria (issue 13): each wheel's detector
peak within 1 %, each instrument channel within 1 % of its coupled peak (largest difference over
the passage).

Friction 0 (rigid rolling) is the primary case. With friction (Tab. 1: 0.3) each impact slips the
flat wheel, so the coupled train's flats are not at their rigid-rolling angle when a group starts:
`--phases coupled` starts each group's wheels at the coupled model's angle then (a validation-only
input that isolates the decomposition from the phase definition), `rigid` is the product's
definition. `--influence` adds a study of L on the trains of `--study-wagons` (one window for all
lengths, sized for the longest). The figures in docs/validation.md ("Decomposed passage versus the
coupled train") and the commands that made them are listed there.
Writes docs/figures/<output>.json, <output>.png (and <output>_influence.png with --influence).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
import warnings
from concurrent.futures import ProcessPoolExecutor

from common import save_fig, save_json

import matplotlib.pyplot as plt

from railsim_node.instruments import load_instruments  # noqa: E402
from railsim_node.instruments.instrument_set import probes_for  # noqa: E402
from railsim_node.passage import Passage, compare, impact_influence_length_m, plan_passage, run_coupled  # noqa: E402
from railsim_node.passage.plan import FLAT_REACH_WAGONS, site_extent_m  # noqa: E402
from railsim_node.sim import load_scenario  # noqa: E402
from railsim_node.sim.params import TrainWheel  # noqa: E402
from railsim_node.sim.simulation import wheel_params  # noqa: E402
from railsim_node.sim.vehicle import build_vehicle  # noqa: E402
from railsim_node.sim.wheel import initial_rotation_rad  # noqa: E402

SPEED_KMH = 100.0
# The coupled train starts this far before the first group: more than a flat's revolution (2 pi R =
# 2.89 m), so every flat wheel makes at least one impact before the group starts (which it misses).
LEAD_M = 3.5
CRIB_CENTRES = (1.5, 2.5, 3.5, 4.5)  # mid-crib 1..4, in sleeper spacings
FLAT = "{length_m: 0.06, angle_deg: 0.0, shape: sharp, depth_m: 0.0}"


FLAT_LAYOUTS = ("several", "first-wagon", "sparse", "none")


def flat_wheels(wagons: int, layout: str = "several") -> list[int]:
    """Wheels with a flat. several: wheel 1, the pair across the first coupling (3, 4), and one
    per later wagon; first-wagon: wheels 1 and 3 (wagon 0's second and last axle) only; sparse:
    wheels 1, 3 and 4 and the second axle of the last wagon but one, so that wagons 4 to N - 5
    (counted from 0) are beyond the flats' two-wagon reach; none: a round train (every group over
    the static decay's influence length, the coupled train still starting the impacts' L before)."""
    if layout == "none":
        return []
    if layout == "first-wagon":
        return [1, 3]
    if layout == "sparse":
        return [1, 3, 4, 4 * (wagons - 2) + 1]
    wheels = [1] if wagons == 1 else [1, 3, 4]
    return wheels + [4 * k + 2 for k in range(2, wagons)]


def window_for(reach_m: float, spacing_m: float) -> int:
    return 2 * math.ceil(reach_m / spacing_m) + 1


def scenario(wagons: int, friction: float, influence_m: float | None = None, window_reach_m: float | None = None,
             flats: str = "several"):
    """The train, its instrument configuration and L (the default for a train with flats if None)."""
    common = ["train.layout=train", f"train.wagons={wagons}", "solver.dt_s=1e-5", f"vehicle.speed_kmh={SPEED_KMH}",
              f"contact.friction_coefficient={friction}", "solver.initial_state=rolling"]
    cfg = load_instruments(None)
    probe = load_scenario(None, common)  # the paper's flat on the leading wheel: a train with flats
    length = impact_influence_length_m(probe) if influence_m is None else influence_m
    lo, hi = site_extent_m(probes_for(cfg, probe), probe.track.sleeper_spacing_m)
    x0 = lo - length - LEAD_M
    reach = length + LEAD_M + (hi - lo) if window_reach_m is None else window_reach_m
    common += [f"track.window_sleepers={window_for(reach, probe.track.sleeper_spacing_m)}", "wheel.flats=[]"]
    offsets = build_vehicle(probe).wheel_offset_m
    speed = SPEED_KMH / 3.6
    entries = []
    for j, w in enumerate(flat_wheels(wagons, flats)):
        x_hit = CRIB_CENTRES[j % len(CRIB_CENTRES)] * probe.track.sleeper_spacing_m
        t_hit = (x_hit - x0 - offsets[w]) / speed
        entries.append(f"{{index: {w}, flats: [{FLAT}], first_flat_contact_time_s: {t_hit:.6f}}}")
    return load_scenario(None, [*common, f"vehicle.start_position_m={x0:.6f}",
                                f"train.wheels=[{', '.join(entries)}]"]), cfg, length


def _phase_time_s(w, theta_rad: float, speed_m_s: float) -> float:
    """first_flat_contact_time_s (>= 0) that starts wheel w at angle theta_rad."""
    rigid_theta = initial_rotation_rad(dataclasses.replace(w, first_flat_contact_time_s=0.0), speed_m_s)
    omega = speed_m_s / w.radius_m
    return ((rigid_theta - theta_rad) / omega) % (2.0 * math.pi / omega)


def with_coupled_phases(plan, angles: dict):
    """The plan with each group's flat wheels starting at the coupled model's angle at its start."""
    groups = []
    for g in plan.groups:
        sc = g.scenario
        local = wheel_params(sc)
        wheels = tuple(TrainWheel(index=w.index, flats=w.flats, extra_load_n=w.extra_load_n,
                                  first_flat_contact_time_s=_phase_time_s(
                                      local[w.index], angles[g.start_step][g.simulated_wheels[w.index]],
                                      sc.vehicle.speed_m_s) if w.flats else w.first_flat_contact_time_s)
                       for w in sc.train.wheels)
        groups.append(dataclasses.replace(g, scenario=dataclasses.replace(
            sc, train=dataclasses.replace(sc.train, wheels=wheels))))
    return dataclasses.replace(plan, groups=tuple(groups))


def group_cost(passage) -> list[dict]:
    return [{**g, "us_per_step": 1e6 * g["wall_time_s"] / max(g["steps"], 1),
             "cpu_us_per_step": 1e6 * g.get("cpu_time_s", 0.0) / max(g["steps"], 1)} for g in passage.groups]


def coupled_timed(sc, cfg, end_step: int, angle_steps: tuple[int, ...]):
    """run_coupled and the CPU time it took (in the process that runs it)."""
    started = time.process_time()
    result = run_coupled(sc, cfg, end_step, angle_steps=angle_steps)
    return result, time.process_time() - started


def passage_timed(plan, cfg, map_=map):
    """The passage and its CPU time: this process's and, run elsewhere, every group's."""
    started = time.process_time()
    passage = Passage(plan, cfg).run(map=map_)
    elsewhere = sum(g["cpu_time_s"] for g in passage.groups) if map_ is not map else 0.0
    return passage, time.process_time() - started + elsewhere


def run_both(plan, sc, cfg, phases: str, workers: int):
    """The coupled model and the passage; with workers > 1 (rigid phases) the coupled model runs
    in a process of its own while the groups run on `workers` others."""
    angle_steps = tuple(g.start_step for g in plan.groups)
    if workers > 1 and phases == "rigid":
        with ProcessPoolExecutor(1) as one, ProcessPoolExecutor(workers) as pool:
            future = one.submit(coupled_timed, sc, cfg, plan.end_step, angle_steps)
            passage, cpu_passage = passage_timed(plan, cfg, pool.map)
            coupled, cpu_coupled = future.result()
        return passage, cpu_passage, coupled, cpu_coupled
    coupled, cpu_coupled = coupled_timed(sc, cfg, plan.end_step, angle_steps)
    if phases == "coupled":
        plan = with_coupled_phases(plan, coupled.wheel_angle_rad)
    passage, cpu_passage = passage_timed(plan, cfg)
    return passage, cpu_passage, coupled, cpu_coupled


def check(wagons: int, friction: float, influence_m: float | None = None, window_reach_m: float | None = None,
          phases: str = "rigid", context_wagons: int = 1, workers: int = 1,
          flats: str = "several", flat_reach_wagons: int = FLAT_REACH_WAGONS) -> tuple[dict, object, object]:
    """One comparison; `influence_m` (the study) is every group's L, else each group takes its own
    (the impacts' if it simulates a flat, the static decay's if not)."""
    sc, cfg, _ = scenario(wagons, friction, influence_m, window_reach_m, flats)
    plan = plan_passage(sc, probes_for(cfg, sc), cfg.probe_every, influence_m=influence_m,
                        context_wagons=context_wagons, flat_reach_wagons=flat_reach_wagons)
    passage, cpu_passage, coupled, cpu_coupled = run_both(plan, sc, cfg, phases, workers)
    c = compare(passage, coupled)
    worst_signal = max(c["signals"].items(), key=lambda kv: kv[1]["relative"])
    measured = [w for w in c["wheels"] if w["relative"] is not None]
    worst_wheel = max(measured, key=lambda w: abs(w["relative"]))
    out = {"wagons": wagons, "flats": flats, "friction": friction, "phases": phases, "context_wagons": context_wagons,
           "flat_reach_wagons": flat_reach_wagons,
           "simulated_wagons": [[g.simulated_wheels[0] // 4, g.simulated_wheels[-1] // 4] for g in plan.groups],
           "window_sleepers": sc.track.window_sleepers, "flat_wheels": flat_wheels(wagons, flats),
           "influence_m": plan.influence_m, "groups": group_cost(passage), "coupled": group_cost(coupled)[0],
           "cpu_s": {"passage": cpu_passage, "coupled": cpu_coupled},
           "worst_signal": {"name": worst_signal[0], **worst_signal[1]}, "worst_wheel": worst_wheel, **c}
    print(f"{wagons} wagons, flats {flats}, friction {friction} ({phases} phases), context {context_wagons}, "
          f"L {'/'.join(f'{g.influence_m:.1f}' for g in plan.groups)} m, "
          f"window {sc.track.window_sleepers}: worst signal {worst_signal[0]} {100 * worst_signal[1]['relative']:.3f} % "
          f"of peak at {worst_signal[1]['at_s']:.5f} s; worst wheel {worst_wheel['wheel']} "
          f"{100 * worst_wheel['relative']:+.3f} %; CPU passage {cpu_passage:.0f} s, coupled {cpu_coupled:.0f} s",
          flush=True)
    return out, passage, coupled


def label(out: dict) -> str:
    phase = f" {out['phases']}" if out["friction"] else ""
    flats = {"first-wagon": " flats on wagon 0", "sparse": " sparse flats", "none": " round"}.get(out.get("flats"), "")
    return (f"{out['wagons']}w{flats} mu {out['friction']:g}{phase}\n"
            f"L {'/'.join(f'{g:.1f}' for g in sorted({x['influence_m'] for x in out['groups']}))} m "
            f"ctx {out['context_wagons']}")


def plot(cases: dict, name: str) -> None:
    """One row per case of more than one wagon (crib 4's load, detector peaks), and a last row with
    every case's worst signal and worst wheel."""
    keys = [k for k, c in cases.items() if c[0]["wagons"] > 1]
    fig, axes = plt.subplots(len(keys) + 1, 2, figsize=(13, 3.0 * (len(keys) + 1)), squeeze=False)
    for row, key in enumerate(keys):
        out, passage, coupled = cases[key]
        ax = axes[row, 0]
        ref, got = coupled.readings["crib_4"], passage.readings["crib_4"]
        n = min(ref.time_s.size, got.time_s.size)
        ax.plot(ref.time_s[:n], ref.channel("load")[:n] / 1e3, lw=0.8, label="coupled")
        ax.plot(got.time_s[:n], got.channel("load")[:n] / 1e3, lw=0.8, ls="--", label="passage (groups)")
        ax.plot(ref.time_s[:n], (got.channel("load")[:n] - ref.channel("load")[:n]) / 1e3, lw=0.8,
                label="difference")
        ax.set(xlabel="t [s]", ylabel="crib 4 load [kN]", title=label(out).replace("\n", ", "))
        ax.legend(fontsize=7)
        ax = axes[row, 1]
        w = [x["wheel"] for x in out["wheels"]]
        rel = [100 * (x["relative"] or 0.0) for x in out["wheels"]]
        ax.bar(w, rel, color=["tab:red" if i in out["flat_wheels"] else "tab:blue" for i in w])
        for level in (1.0, -1.0):
            ax.axhline(level, color="k", lw=0.5, ls=":")
        ax.set(xlabel="wheel (red: flat)", ylabel="detector peak, passage - coupled [%]")
    labels = [label(c[0]) for c in cases.values()]
    worst_signal = [100 * c[0]["worst_signal"]["relative"] for c in cases.values()]
    worst_wheel = [100 * abs(c[0]["worst_wheel"]["relative"]) for c in cases.values()]
    for ax, values, what in ((axes[-1, 0], worst_signal, "worst signal, % of its peak"),
                             (axes[-1, 1], worst_wheel, "worst detector peak, |%|")):
        ax.bar(range(len(values)), values)
        ax.axhline(1.0, color="k", lw=0.5, ls=":")
        ax.set_xticks(range(len(values)), labels, fontsize=6)
        ax.set(ylabel=what, yscale="log")
    save_fig(fig, "Decomposed passage versus the coupled train (100 km/h, dt 1e-5)", f"{name}.png")


def plot_influence(outs: dict, name: str) -> None:
    """The influence study: each signal's largest difference against L (one wagon, rigid rolling)."""
    study = sorted((o for key, o in outs.items() if "_influence_" in key), key=lambda o: o["influence_m"])
    if not study:
        return
    fig, ax = plt.subplots(figsize=(8, 4.5))
    lengths = [o["influence_m"] for o in study]
    for signal in ("rail_foot_4.acceleration_up", "crib_3.load", "crib_4.load", "pad_4.force", "sleeper_4_acc.acceleration_up"):
        if signal in study[0]["signals"]:
            ax.plot(lengths, [100 * o["signals"][signal]["relative"] for o in study], marker="o", label=signal)
    ax.plot(lengths, [100 * o["worst_signal"]["relative"] for o in study], "k--", label="worst signal")
    ax.axhline(0.5, color="k", lw=0.5, ls=":")
    ax.set(xlabel="influence length L [m]", ylabel="largest difference, % of the coupled peak", yscale="log")
    ax.legend(fontsize=7)
    save_fig(fig, "Missed impacts against the influence length (1 wagon, friction 0)", f"{name}.png")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wagons", type=int, nargs="*", default=[1, 3])
    ap.add_argument("--friction", type=float, nargs="+", default=[0.0, 0.3])
    ap.add_argument("--phases", nargs="+", default=["coupled", "rigid"], choices=["coupled", "rigid"],
                    help="wheel phases at a group's start when friction > 0")
    ap.add_argument("--context", type=int, nargs="+", default=[1], help="context wagons on each side")
    ap.add_argument("--flats", default="several", choices=FLAT_LAYOUTS, help="which wheels have a flat")
    ap.add_argument("--reach", type=int, default=FLAT_REACH_WAGONS, help="the flats' reach in wagons (plan_passage)")
    ap.add_argument("--influence", type=float, nargs="*", default=[], help="influence lengths to study, m")
    ap.add_argument("--study-wagons", type=int, nargs="+", default=[1], help="trains of the influence study")
    ap.add_argument("--output", default="passage_check", help="name of the .json and .png in docs/figures")
    ap.add_argument("--workers", type=int, default=1,
                    help="local processes for the groups (rigid phases: the coupled model in one more)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # AccuracyWarnings: both models run at the same dt, compared with each other
    cases = {}
    for wagons in args.wagons:
        for friction in args.friction:
            for phases in (args.phases if friction else ["rigid"]):
                for context in args.context:
                    cases[f"{wagons}_wagons_friction_{friction}_{phases}_context_{context}"] = check(
                        wagons, friction, phases=phases, context_wagons=context, workers=args.workers,
                        flats=args.flats, flat_reach_wagons=args.reach)
    study_reach = max(args.influence, default=0.0) + LEAD_M + 3.0
    for wagons in args.study_wagons:
        for length in args.influence:
            cases[f"{wagons}_wagons_friction_0_influence_{length}_m"] = check(wagons, 0.0, length, study_reach,
                                                                              workers=args.workers, flats=args.flats,
                                                                              flat_reach_wagons=args.reach)
    outs = {key: c[0] for key, c in cases.items()}
    save_json(f"{args.output}.json", outs)
    plot(cases, args.output)
    plot_influence(outs, f"{args.output}_influence")


if __name__ == "__main__":
    main()
