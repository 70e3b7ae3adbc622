"""Small scenarios for fast tests: dt = 1e-5 and the flat's first contact at 10 ms."""

from railsim_node.sim import Simulation, load_scenario

QUICK = ["solver.dt_s=1e-5", "wheel.first_flat_contact_time_s=0.01", "solver.duration_s=0.02"]


def quick_scenario(*overrides):
    return load_scenario(None, [*QUICK, *overrides])


def run_quick(*overrides):
    sim = Simulation(quick_scenario(*overrides))
    block = sim.run()
    return sim, block, sim.summary()
