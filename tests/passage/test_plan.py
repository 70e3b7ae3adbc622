"""The passage's plan: wheel groups, influence length, time offsets and wheel phases, and the
streaming superposition's bookkeeping (no simulation: groups' results are given)."""

import dataclasses
import math

import numpy as np
import pytest

from railsim_node.instruments import load_instruments
from railsim_node.instruments.instrument_set import probes_for
from railsim_node.passage import GroupResult, Passage, decay_length_m, influence_length_m, plan_passage
from railsim_node.passage.plan import site_extent_m
from railsim_node.sim import ParameterError, load_scenario
from railsim_node.sim.simulation import wheel_params
from railsim_node.sim.vehicle import build_vehicle
from railsim_node.sim.wheel import initial_rotation_rad

CONFIG = load_instruments(None)
FLAT = "{length_m: 0.06, angle_deg: 0.0, shape: sharp, depth_m: 0.0}"


def train(wagons, *overrides):
    return load_scenario(None, ["train.layout=train", f"train.wagons={wagons}", "solver.dt_s=1e-5",
                                "wheel.flats=[]", *overrides])


def plan_of(sc, **kw):
    return plan_passage(sc, probes_for(CONFIG, sc), CONFIG.probe_every, **kw)


def test_decay_length_is_the_beam_on_elastic_foundation_value():
    sc = train(1)
    assert decay_length_m(sc) == pytest.approx(0.84, abs=0.005)  # 31.8 MN/m a sleeper (issue 13)
    # Static deflection exp(-beta x) (cos + sin)(beta x) at the 3.42 m between coupled wagons' end axles: -2.4 %.
    x = 13.92 - 8.65 - 1.85
    beta = 1.0 / decay_length_m(sc)
    assert math.exp(-beta * x) * (math.cos(beta * x) + math.sin(beta * x)) == pytest.approx(-0.024, abs=5e-4)
    # Outside the influence length the envelope is below the tolerance.
    for tol in (1e-2, 1e-3):
        assert math.sqrt(2) * math.exp(-beta * influence_length_m(sc, tol)) == pytest.approx(tol)


def test_groups_are_whole_wagons_with_the_train_offsets_and_static_loads():
    sc = train(3, f"train.wheels=[{{index: 4, extra_load_n: 20000.0}}, {{index: 3, flats: [{FLAT}]}}]")
    plan = plan_of(sc)
    full = build_vehicle(sc)
    assert [g.wheels for g in plan.groups] == [(0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11)]
    assert np.allclose(plan.wheel_offset_m, full.wheel_offset_m)
    assert np.allclose(plan.static_wheel_load_n, full.static_wheel_loads_n(), rtol=1e-12)
    assert plan.static_wheel_load_n[4] > plan.static_wheel_load_n[5] + 15e3  # the extra load went to wheel 4
    pairs = plan_of(sc, wagons_per_group=2).groups
    assert [g.wheels for g in pairs] == [tuple(range(8)), (8, 9, 10, 11)]


def test_offsets_start_and_end_one_influence_length_from_the_site():
    sc = train(3, "vehicle.start_position_m=-20.0")
    plan = plan_of(sc)
    lo, hi = site_extent_m(probes_for(CONFIG, sc), sc.track.sleeper_spacing_m)
    v, dt, x0 = sc.vehicle.speed_m_s, sc.solver.dt_s, sc.vehicle.start_position_m
    for g in plan.groups:
        lead = x0 + g.wheel_offset_m[0] + v * g.start_step * dt  # the core's leading wheel at its start
        ahead = sc.train.wagon_length_m if g.index > 0 else 0.0  # the context wagon ahead of it
        assert g.scenario.vehicle.start_position_m == pytest.approx(lead + ahead)
        assert lo - plan.influence_m - v * dt <= lead <= lo - plan.influence_m
        last = x0 + g.wheel_offset_m[-1] + v * g.end_step * dt
        assert hi + plan.influence_m <= last <= hi + plan.influence_m + v * dt
        assert g.n_steps == plan.groups[0].n_steps  # the same run for every wagon
    # The time offset of each group is its distance behind the leading wheel over the speed.
    starts = np.array([g.start_step for g in plan.groups]) * dt
    assert np.allclose(np.diff(starts), sc.train.wagon_length_m / v, atol=dt)
    assert plan.end_step == plan.groups[-1].end_step


def test_a_group_already_at_the_site_starts_with_the_train():
    plan = plan_of(train(1, "vehicle.start_position_m=0.0"))
    assert plan.groups[0].start_step == 0


def test_start_steps_fall_on_the_probe_grid():
    sc = train(3, "vehicle.start_position_m=-20.0")
    plan = plan_passage(sc, probes_for(CONFIG, sc), probe_every=7)
    assert all(g.start_step % 7 == 0 for g in plan.groups)


def test_each_group_wheel_has_the_train_wheels_angle_at_the_group_start():
    sc = train(3, "vehicle.start_position_m=-20.0",
               f"train.wheels=[{{index: 9, flats: [{FLAT}], first_flat_contact_time_s: 0.05}}, "
               f"{{index: 4, flats: [{FLAT}], first_flat_contact_time_s: 2.5}}]")
    plan = plan_of(sc)
    train_wheels = wheel_params(sc)
    v, r = sc.vehicle.speed_m_s, sc.wheel.radius_m
    for g in plan.groups:
        local = wheel_params(g.scenario)
        for j, i in enumerate(g.simulated_wheels):
            assert local[j].flats == train_wheels[i].flats
            if not local[j].flats:
                continue
            start_s = g.start_step * sc.solver.dt_s
            rolled = initial_rotation_rad(train_wheels[i], v) + v / r * start_s
            diff = (initial_rotation_rad(local[j], v) - rolled + math.pi) % (2 * math.pi) - math.pi
            assert abs(diff) < 1e-9
            assert local[j].first_flat_contact_time_s >= 0.0


@pytest.mark.parametrize("kwargs, key", [({"wagons_per_group": 4}, "wagons_per_group"),
                                         ({"influence_m": 300.0}, "influence_m"),
                                         ({"influence_m": 0.0}, "influence_m"),
                                         ({"context_wagons": -1}, "context_wagons"),
                                         ({"flat_reach_wagons": 11}, "flat_reach_wagons")])
def test_bad_plans_are_refused_naming_the_parameter(kwargs, key):
    with pytest.raises(ParameterError, match=key):
        plan_of(train(3), **kwargs)


def test_a_nonlinear_track_is_refused():
    with pytest.raises(ParameterError, match="track.gap_sleepers"):
        plan_of(train(2, "track.gap_sleepers=[{sleeper: 3, gap_m: 0.001}]"))


def test_a_single_wheel_is_not_a_train():
    with pytest.raises(ParameterError, match="train.layout"):
        plan_of(load_scenario(None, []))


def _constant_groups(plan, n_probes):
    """A stand-in for map(run_group, tasks): group g's probes read g + 1 over its whole run."""
    def fake_map(function, tasks):
        for task in tasks:
            yield GroupResult(task.group, np.full((task.n_steps, n_probes), task.group + 1.0), [], 0, task.n_steps, 0.0)
    return fake_map


def _superposed(sc):
    """The plan of sc and its passage over constant stand-in groups; the passage's sample grid
    and sum checked against each group's run (every sample once, in order, each group's at its
    offset)."""
    plan = plan_of(sc)
    passage = Passage(plan, CONFIG)
    n_probes = len(passage.probes)
    blocks = [block.probe_time_s for block, _, _ in passage.stream(map=_constant_groups(plan, n_probes))]
    result = passage.run(map=_constant_groups(plan, n_probes))
    n = np.arange(1, plan.end_step + 1)
    assert np.array_equal(np.concatenate(blocks), n * sc.solver.dt_s)  # the streamed blocks, in order
    assert np.array_equal(result.probe_time_s, n * sc.solver.dt_s)
    expected = sum(np.where((n > g.start_step) & (n <= g.end_step), g.index + 1.0, 0.0) for g in plan.groups)
    assert np.array_equal(result.probe_values[:, 0], expected)
    assert np.array_equal(result.probe_values, np.repeat(result.probe_values[:, :1], n_probes, axis=1))
    return plan, passage


def test_superposition_places_each_group_at_its_offset_and_streams():
    plan, passage = _superposed(train(5, "vehicle.start_position_m=-20.0"))
    # Flat memory: the buffer never holds more than about one group's run, whatever the train's length.
    assert passage.accumulator.peak_samples <= plan.groups[0].n_steps + 1


def test_groups_starting_out_of_train_order_are_merged_exactly():
    """Flats on the last wagon of five: its group and the two within the flats' reach (55 m) start
    before the round groups ahead of them (6.1 m), so the passage is final only up to the
    earliest start of the groups still to come, not up to the next group's."""
    sc = train(5, "vehicle.start_position_m=-20.0", f"train.wheels=[{{index: 17, flats: [{FLAT}]}}]")
    plan, passage = _superposed(sc)
    starts = [g.start_step for g in plan.groups]
    assert [g.influence_m > 30.0 for g in plan.groups] == [False, False, True, True, True]
    assert starts[2] < starts[0] < starts[1] and starts[2] < starts[3] < starts[4]
    assert plan.end_step == plan.groups[-1].end_step > plan.groups[1].end_step
    # Memory: at most the flat groups' run and the round groups started ahead of them.
    assert passage.accumulator.peak_samples <= plan.end_step - min(starts) + 1


@pytest.mark.parametrize("wagons", [2, 6, 20, 150])  # 150: the upper bound of train.wagons
def test_cost_and_memory_scale_with_the_groups(wagons):
    sc = train(wagons, "vehicle.start_position_m=-20.0")
    plan = plan_of(sc)
    one = plan_of(train(1, "vehicle.start_position_m=-20.0")).groups[0]
    assert len(plan.groups) == wagons
    assert sum(g.n_steps for g in plan.groups) == pytest.approx(wagons * one.n_steps, abs=wagons)
    # Each simulation holds its wagon and a context wagon on each side (where there is one).
    assert [g.scenario.train.wagons for g in plan.groups] == [2] + [3] * (wagons - 2) + [2]
    assert [g.wheels for g in plan.groups] == [tuple(range(4 * k, 4 * k + 4)) for k in range(wagons)]
    passage = Passage(plan, CONFIG)
    passage.run(map=_constant_groups(plan, len(passage.probes)))
    assert passage.accumulator.peak_samples <= one.n_steps + 1


def test_a_group_does_not_start_with_a_flat_on_the_rail():
    from railsim_node.passage.plan import _flat_at_contact
    from railsim_node.sim import Simulation
    sc = train(1, "vehicle.start_position_m=-20.0")
    planned = plan_of(sc).groups[0].start_step * sc.solver.dt_s
    v, r = sc.vehicle.speed_m_s, sc.wheel.radius_m
    t_first = planned - 0.03 * r / v  # the flat's leading edge reached the rail 0.03 rad before
    sc = train(1, "vehicle.start_position_m=-20.0",
               f"train.wheels=[{{index: 2, flats: [{FLAT}], first_flat_contact_time_s: {t_first}}}]")
    wheels = wheel_params(sc)
    assert _flat_at_contact(wheels, range(4), planned, v)
    group = plan_of(sc).groups[0]
    start_s = group.start_step * sc.solver.dt_s
    assert start_s < planned and not _flat_at_contact(wheels, range(4), start_s, v)
    Simulation(group.scenario)  # its static equilibrium converges


def test_each_group_holds_its_neighbours_as_context():
    sc = train(4, "vehicle.start_position_m=-20.0")
    plan = plan_of(sc)
    assert [g.simulated_wheels for g in plan.groups] == [tuple(range(0, 8)), tuple(range(0, 12)),
                                                          tuple(range(4, 16)), tuple(range(8, 16))]
    assert [g.probe_wheels for g in plan.groups] == [(0, 1, 2, 3), (4, 5, 6, 7), (4, 5, 6, 7), (4, 5, 6, 7)]
    for g in plan.groups:  # the probe wheels are the core, in the group's numbering
        assert tuple(g.simulated_wheels[j] for j in g.probe_wheels) == g.wheels
    alone = plan_of(sc, context_wagons=0)
    assert all(g.probe_wheels is None and g.simulated_wheels == g.wheels for g in alone.groups)
    # With or without context, a core's run is the same: its wheels over the site.
    assert [g.start_step for g in alone.groups] == [g.start_step for g in plan.groups]
    assert [g.n_steps for g in alone.groups] == [g.n_steps for g in plan.groups]


def test_a_groups_simulation_reaches_the_flat_wagons_two_wagons_away():
    """Flats on wagons 1 and 7 of nine: each group holds its neighbours and every flat wagon within
    two wagons of its core (and the wagons between); a group whose core has a flat holds every
    wagon within two; wagon 4, three wagons from either, keeps its plain context. The reach is the
    plan's parameter (0: the plain context)."""
    sc = train(9, "vehicle.start_position_m=-20.0", f"train.wheels=[{{index: 5, flats: [{FLAT}]}}, "
                                                    f"{{index: 30, flats: [{FLAT}]}}]")
    wagons = [(g.simulated_wheels[0] // 4, g.simulated_wheels[-1] // 4) for g in plan_of(sc).groups]
    assert wagons == [(0, 1), (0, 3), (1, 3), (1, 4), (3, 5), (4, 7), (5, 7), (5, 8), (7, 8)]
    plain = [(g.simulated_wheels[0] // 4, g.simulated_wheels[-1] // 4) for g in plan_of(sc, flat_reach_wagons=0).groups]
    assert plain == [(max(0, k - 1), min(8, k + 1)) for k in range(9)]
    for g in plan_of(sc).groups:  # the probes are driven by the core's wheels alone
        assert tuple(g.simulated_wheels[j] for j in g.probe_wheels) == g.wheels


def test_only_groups_simulating_a_flat_take_the_impacts_influence_length():
    """A flat on wagon 0 of four: the groups of wagons 0 to 2 (wagon 0 in their simulation: its
    context, or within the flats' reach) run over the impacts' reach in a window sized for it;
    wagon 3, round with round context, over the static decay in the scenario's own window, which
    holds the site from there."""
    from railsim_node.passage.plan import FLAT_CLEARANCE_RAD, IMPACT_INFLUENCE_M
    sc = train(4, "vehicle.start_position_m=-60.0", f"train.wheels=[{{index: 1, flats: [{FLAT}]}}]")
    plan = plan_of(sc)
    static = influence_length_m(sc)
    assert [g.influence_m for g in plan.groups] == [IMPACT_INFLUENCE_M] * 3 + [pytest.approx(static)]
    assert [g.simulated_wheels for g in plan.groups][2:] == [tuple(range(0, 16)), tuple(range(8, 16))]
    assert plan.influence_m == IMPACT_INFLUENCE_M
    lo, hi = plan.site_m
    v, dt, x0 = sc.vehicle.speed_m_s, sc.solver.dt_s, sc.vehicle.start_position_m
    # A group starts earlier while its flat is at the rail: by at most the flat's arc with the
    # clearance on both sides, and the step back that crosses it.
    backed_off_m = 0.06 + 4 * FLAT_CLEARANCE_RAD * sc.wheel.radius_m
    for g in plan.groups:
        lead = x0 + g.wheel_offset_m[0] + v * g.start_step * dt
        last = x0 + g.wheel_offset_m[-1] + v * g.end_step * dt
        assert lo - g.influence_m - backed_off_m <= lead <= lo - g.influence_m
        assert hi + g.influence_m <= last <= hi + g.influence_m + v * dt
        reach = (g.scenario.track.window_sleepers // 2) * sc.track.sleeper_spacing_m
        assert reach >= g.influence_m + hi - lo
    assert plan.groups[3].scenario.track.window_sleepers == sc.track.window_sleepers
    assert plan.groups[0].scenario.track.window_sleepers > sc.track.window_sleepers
    assert plan.groups[3].n_steps < plan.groups[0].n_steps / 3
    # A user's influence_m is one length for the whole train.
    assert {g.influence_m for g in plan_of(sc, influence_m=12.0).groups} == {12.0}


def test_the_influence_length_covers_impacts_and_the_window_holds_the_site():
    from railsim_node.passage.plan import IMPACT_INFLUENCE_M
    round_wheels = train(2)
    assert plan_of(round_wheels).influence_m == pytest.approx(influence_length_m(round_wheels))
    flat = train(2, f"train.wheels=[{{index: 5, flats: [{FLAT}]}}]")
    plan = plan_of(flat)
    assert plan.influence_m == IMPACT_INFLUENCE_M > influence_length_m(flat)
    lo, hi = plan.site_m
    for g in plan.groups:  # the window reaches the site from the core's leading wheel at its start
        reach = (g.scenario.track.window_sleepers // 2) * flat.track.sleeper_spacing_m
        assert reach >= plan.influence_m + hi - lo
    assert flat.track.window_sleepers == 40  # the scenario itself is left as it is


def _full_world_bays(sim):
    """World bay numbers (bay j from sleeper j) that are full FE in the simulation's window now."""
    e, rail_w = sim.track.elements_per_bay, sim.system.dofs.rail_w
    first = int(round(sim.state.window_origin_m / sim.system.bay_m))
    return {first + j for j in range(sim.track.window_sleepers - 1) if rail_w[j * e + 1] >= 0}


def test_a_group_gets_the_trains_full_bays_where_its_wheels_are():
    """A group's window moves when the train's leading wheel passes a sleeper (window_phase_m), so
    its full-FE bays around its wheels are the coupled train's, whose probes read the rail there."""
    from railsim_node.sim import Simulation
    sc = train(3, "vehicle.start_position_m=-20.0", "track.window_sleepers=30")
    plan = plan_of(sc, influence_m=2.0)
    last = plan.groups[-1]
    assert 0.0 < last.window_phase_m < sc.track.sleeper_spacing_m  # 13.92 m is not whole bays
    start_s = last.start_step * sc.solver.dt_s
    coupled = Simulation(dataclasses.replace(sc, vehicle=dataclasses.replace(
        sc.vehicle, start_position_m=sc.vehicle.start_position_m + sc.vehicle.speed_m_s * start_s)))
    phased = Simulation(last.scenario, window_phase_m=last.window_phase_m)
    unphased = Simulation(last.scenario)
    bay = sc.track.sleeper_spacing_m
    near = {int(math.floor((coupled.state.window_origin_m + x) / bay)) + k
            for x in coupled.state.wheel_x[4:] for k in (-1, 0, 1)}  # the bays under the group's wheels
    assert near <= _full_world_bays(coupled)
    assert _full_world_bays(phased) & near == _full_world_bays(coupled) & near
    assert _full_world_bays(unphased) != _full_world_bays(phased)
    with pytest.raises(ParameterError, match="window_phase_m"):
        Simulation(last.scenario, window_phase_m=bay)
