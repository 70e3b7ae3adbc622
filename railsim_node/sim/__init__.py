"""The physics core: plain numpy/scipy/numba, no ROS, no MCAP, no rerun."""

from .params import ParameterError, Scenario
from .scenario import load_scenario, scenario_from_data, scenario_to_yaml
from .simulation import SampleBlock, Simulation, SimulationError, TrackState

__all__ = ["ParameterError", "Scenario", "SampleBlock", "Simulation", "SimulationError", "TrackState",
           "load_scenario", "scenario_from_data", "scenario_to_yaml"]
