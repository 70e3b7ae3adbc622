"""Wayside instruments (strain-gauge shear bridges, accelerometers, pad load cells) and a wheel
impact load detector on top of the core's probes. No ROS here: railsim_node/ros/instrument_messages.py
turns readings into messages."""

from .config import InstrumentConfig, InstrumentSpec, load_instruments
from .detector import WheelDetector, WheelSummary
from .instrument_set import InstrumentSet, Reading, instrumented_simulation, probes_for, simulation_for

__all__ = ["InstrumentConfig", "InstrumentSpec", "InstrumentSet", "Reading", "WheelDetector", "WheelSummary",
           "instrumented_simulation", "load_instruments", "probes_for", "simulation_for"]
