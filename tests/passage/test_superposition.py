"""The decomposed passage against the coupled model (one window), dt 1e-5, 60 mm flats, rigid
rolling (friction 0): issue 13's criteria (each wheel's detector peak within 1 %, each instrument
channel within 1 % of its peak), the force replay's exactness, and context wheels kept out of the
sum. Both models get a window that holds the site over the whole run (L + lead + site ahead)."""

import dataclasses
import math
import warnings

import numpy as np
import pytest

from railsim_node.instruments import load_instruments
from railsim_node.instruments.instrument_set import probes_for
from railsim_node.passage import Passage, compare, plan_passage, run_coupled, run_group
from railsim_node.passage.plan import site_extent_m
from railsim_node.sim import Simulation, load_scenario

SPEED_M_S = 100.0 / 3.6
CONFIG = load_instruments(None)
FLAT = "{length_m: 0.06, angle_deg: 0.0, shape: sharp, depth_m: 0.0}"
CRIB_M = (1.5 * 0.5435, 2.5 * 0.5435, 3.5 * 0.5435)  # mid-cribs 1-3
WAGON_OFFSETS_M = (0.0, -1.85, -8.65, -10.5)


def train(wagons: int, lead_m: float, flats: dict[int, float], friction: float = 0.0, influence_m=None):
    """The train (flat wheel -> where it hits) whose core starts lead_m before the plan's first
    group, and its plan (each group's own L unless influence_m); a window that reaches the site
    from L + lead_m away (L: the impacts')."""
    base = load_scenario(None, ["train.layout=train", f"train.wagons={wagons}"])
    probes = probes_for(CONFIG, base)
    lo, hi = site_extent_m(probes, base.track.sleeper_spacing_m)
    length = plan_passage(base, probes, influence_m=influence_m).influence_m  # base has a flat: the impacts' L
    x0 = lo - length - lead_m
    window = 2 * math.ceil((length + lead_m + hi - lo) / base.track.sleeper_spacing_m) + 1
    wheels = ", ".join(f"{{index: {w}, flats: [{FLAT}], first_flat_contact_time_s: "
                       f"{(x - x0 - WAGON_OFFSETS_M[w % 4] + (w // 4) * 13.92) / SPEED_M_S}}}"
                       for w, x in flats.items())
    sc = load_scenario(None, [
        "train.layout=train", f"train.wagons={wagons}", "solver.dt_s=1e-5", "wheel.flats=[]",
        "solver.initial_state=rolling",  # the coupled model starts as the groups do
        f"contact.friction_coefficient={friction}", f"track.window_sleepers={window}",
        f"vehicle.start_position_m={x0}", f"train.wheels=[{wheels}]"])
    return sc, plan_passage(sc, probes, CONFIG.probe_every, influence_m=influence_m)


def both(sc, plan):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # AccuracyWarning of dt 1e-5: both models alike
        return Passage(plan, CONFIG).run(), run_coupled(sc, CONFIG, plan.end_step)


def assert_within_one_percent(passage, coupled):
    c = compare(passage, coupled)
    assert max(w["coupled_peak_load_n"] for w in c["wheels"]) > 250e3  # a flat was measured
    for w in c["wheels"]:
        assert abs(w["relative"]) < 0.01, w
        assert w["passage_bridge"] == w["coupled_bridge"]
    for name, s in c["signals"].items():
        assert s["relative"] < 0.01, (name, s)


@pytest.mark.slow
def test_a_group_starting_with_the_train_is_the_coupled_model():
    sc, plan = train(1, 0.0, {1: CRIB_M[2]})
    passage, coupled = both(sc, plan)
    assert plan.groups[0].start_step == 0
    assert np.allclose(passage.probe_values, coupled.probe_values, rtol=0, atol=1e-9)
    c = compare(passage, coupled)
    assert max(s["relative"] for s in c["signals"].values()) < 1e-9
    assert max(abs(w["relative"]) for w in c["wheels"]) < 1e-9


@pytest.mark.slow
def test_one_wagon_starting_later_meets_the_criteria():
    """The group misses the impacts of more than a revolution (3.5 m) before its start."""
    sc, plan = train(1, 3.5, {1: CRIB_M[2]})
    passage, coupled = both(sc, plan)
    assert plan.groups[0].start_step > 12000
    assert passage.probe_time_s.size == coupled.probe_time_s.size == plan.end_step
    assert_within_one_percent(passage, coupled)


@pytest.mark.slow
def test_two_wagons_with_flats_across_the_coupling_meet_the_criteria():
    """Wheels 3 and 4 (the end axles of two coupled wagons, 3.42 m apart) both flat: each group
    holds the other wagon as context, so each impact's effect on the neighbour is in its forces."""
    sc, plan = train(2, 3.5, {3: CRIB_M[1], 4: CRIB_M[2]})
    assert [g.simulated_wheels for g in plan.groups] == [tuple(range(8))] * 2
    passage, coupled = both(sc, plan)
    assert_within_one_percent(passage, coupled)


def _reusing(runs: list):
    """map(run_group, tasks) that runs each distinct task once over the test (shared groups)."""
    def map_(function, tasks):
        for task in tasks:
            done = next((r for t, r in runs if t == task), None)
            if done is None:
                done = function(task)
                runs.append((task, done))
            yield done
    return map_


@pytest.mark.slow
def test_round_groups_over_the_static_decay_give_the_passage_of_impact_length_groups(monkeypatch):
    """Flats on wagon 0 only (wheels 1 and 3): wagons 0 and 1 (wagon 0 its context) run over the
    impacts' reach, wagon 2 (round, round context) over the static decay's, a shorter run that
    starts later relative to its wheels. The merged passage is the one whose every
    group runs over the impacts' reach (the design before) to within half the 1 % criteria (the
    budget the impacts' influence length leaves to the rest; the round group's shorter run is its
    one source of difference: it starts rolling, and its end cuts the sleepers' ringing). Not
    against the coupled train: this case misses the criteria with either design, by the same
    amount (docs/validation.md, "Round groups beyond the flats' context"). The impacts' reach is
    cut from 55 to 20 m: the flat groups' runs are 43 % as long on 44 % of the sleepers, and what
    is compared is the round group's own length, which that reach does not enter."""
    monkeypatch.setattr("railsim_node.passage.plan.IMPACT_INFLUENCE_M", 20.0)
    from railsim_node.passage.plan import IMPACT_INFLUENCE_M
    sc, _ = train(3, 3.5, {1: CRIB_M[0], 3: CRIB_M[1]})  # passage_check.py --flats first-wagon
    # Without the flats' reach (which would put wagon 0 into wagon 2's group, making all three
    # groups flat ones), so that the round group's own length is what is compared.
    plan = plan_passage(sc, probes_for(CONFIG, sc), CONFIG.probe_every, flat_reach_wagons=1)
    assert [g.influence_m for g in plan.groups] == [IMPACT_INFLUENCE_M] * 2 + [pytest.approx(6.1, abs=0.05)]
    assert plan.groups[2].n_steps < plan.groups[1].n_steps / 2
    long = plan_passage(sc, probes_for(CONFIG, sc), CONFIG.probe_every, influence_m=IMPACT_INFLUENCE_M,
                        flat_reach_wagons=1)
    assert Passage(long, CONFIG).tasks()[:2] == Passage(plan, CONFIG).tasks()[:2]  # the flat groups: the same
    runs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reference = Passage(long, CONFIG).run(map=_reusing(runs))
        passage = Passage(plan, CONFIG).run(map=_reusing(runs))
    assert len(runs) == 4  # groups 0 and 1 ran once for both
    assert passage.probe_time_s.size == plan.end_step < reference.probe_time_s.size  # compared up to plan's end
    c = compare(passage, reference)
    assert max(w["coupled_peak_load_n"] for w in c["wheels"]) > 250e3  # a flat was measured
    for w in c["wheels"]:
        assert abs(w["relative"]) < 1e-3, w
    for name, s in c["signals"].items():
        assert s["relative"] < 5e-3, (name, s)


def short_group(wagons: int, context_wagons: int, initial_state: str, steps: int = 3000):
    sc, plan = train(wagons, 0.0, {3: CRIB_M[0], 4: CRIB_M[1]}, influence_m=2.0)
    plan = plan_passage(sc, probes_for(CONFIG, sc), CONFIG.probe_every, influence_m=2.0,
                        context_wagons=context_wagons, flat_reach_wagons=context_wagons)  # 0: no context at all
    tasks = [dataclasses.replace(t, n_steps=steps, scenario=dataclasses.replace(
        t.scenario, solver=dataclasses.replace(t.scenario.solver, initial_state=initial_state)))
        for t in Passage(plan, CONFIG).tasks()]
    return sc, plan, tasks


# The replay is exact to rounding from a start at rest. From a rolling start (a group's) its
# velocity and acceleration at t = 0 are second differences over ROLLING_SHIFT_M of equilibria
# whose track parts agree to the rounding of an ill-conditioned solve (about 1e-12 m here), which
# they multiply by (V / shift)^2: measured 5e-8 of a channel's peak.
REPLAY_EXACT = {"static": 1e-9, "rolling": 1e-6}


@pytest.mark.parametrize("initial_state", ["static", "rolling"])
def test_a_group_without_context_reads_the_whole_track(initial_state):
    """No context: the probes read the whole track state, which is the replay of every wheel's forces."""
    sc, plan, tasks = short_group(2, 0, initial_state)
    task = tasks[0]
    assert task.probe_wheels is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        whole = run_group(task).probe_values
        sim = Simulation(task.scenario, probes=task.probes, probe_every=task.probe_every, probe_wheels=(0, 1, 2, 3))
        replayed = sim.step(task.n_steps).probe_values
    peak = np.abs(whole).max(axis=0)
    assert (peak > 0).all()
    assert np.abs(replayed - whole).max(axis=0) / peak == pytest.approx(0, abs=REPLAY_EXACT[initial_state])


@pytest.mark.parametrize("initial_state", ["static", "rolling"])
def test_context_wheels_are_kept_out_of_the_sum(initial_state):
    sc, plan, tasks = short_group(2, 1, initial_state)
    assert [g.wheels for g in plan.groups] == [(0, 1, 2, 3), (4, 5, 6, 7)]
    assert [t.probe_wheels for t in tasks] == [(0, 1, 2, 3), (4, 5, 6, 7)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        core = run_group(tasks[0])
        context = run_group(dataclasses.replace(tasks[0], probe_wheels=(4, 5, 6, 7)))
        whole = run_group(dataclasses.replace(tasks[0], probe_wheels=None))
    assert [w["wheel"] for w in core.wheels] == [0, 1, 2, 3]  # the core's wheels only
    assert [w["offset_m"] for w in core.wheels] == [w["offset_m"] for w in whole.wheels[:4]]
    peak = np.abs(whole.probe_values).max(axis=0)
    assert np.abs(core.probe_values + context.probe_values - whole.probe_values).max(axis=0) / peak == \
        pytest.approx(0, abs=REPLAY_EXACT[initial_state])
    assert (np.abs(context.probe_values).max(axis=0) / peak > 0.05).any()  # the context does load the track


def test_groups_on_local_processes_give_the_serial_result():
    from concurrent.futures import ProcessPoolExecutor
    sc = load_scenario(None, ["train.layout=train", "train.wagons=2", "solver.dt_s=1e-5", "wheel.flats=[]",
                              "vehicle.start_position_m=-2.0",
                              f"train.wheels=[{{index: 4, flats: [{FLAT}], first_flat_contact_time_s: 0.6}}]"])
    plan = plan_passage(sc, probes_for(CONFIG, sc), CONFIG.probe_every, influence_m=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        serial = Passage(plan, CONFIG).run()
        with ProcessPoolExecutor(max_workers=2) as pool:
            parallel = Passage(plan, CONFIG).run(map=pool.map)
    assert len(plan.groups) == 2
    assert np.array_equal(serial.probe_values, parallel.probe_values)
    assert serial.detector_wheels == parallel.detector_wheels
