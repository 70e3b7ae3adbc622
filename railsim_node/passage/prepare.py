"""What a train passage needs before its first group runs, the same for `railsim simulate`
(commands/passage_run.py) and the node (ros/passage_player.py), so that a change to the setup is
made once: the site checked against the train, the plan of wheel groups, the ground truth.

    prepared = prepare_passage(scenario, load_instruments(path))   # ParameterError: one line
    Passage(prepared.plan, prepared.config).stream(map=...)
"""

from __future__ import annotations

from dataclasses import dataclass

from ..instruments.config import InstrumentConfig
from ..instruments.filters import decimation_factor
from ..instruments.instrument_set import probe_rate_hz, probes_for, rate_key
from ..sim import ParameterError, Scenario
from .plan import PassagePlan, plan_passage, site_extent_m
from .truth import truth_csv, truth_rows

SITE_MAX_AHEAD_M = 100.0  # the site's first instrument, at most this far ahead of the leading wheel at t = 0


@dataclass(frozen=True)
class PreparedPassage:
    scenario: Scenario
    config: InstrumentConfig
    plan: PassagePlan
    truth: list[dict]  # truth.truth_rows, one per wheel
    truth_csv: str  # the same as CSV text (the file beside the MCAP, its topic and attachment)


def check_site(scenario: Scenario, config: InstrumentConfig) -> None:
    """The site must lie ahead of the train on the track a passage runs on, and the instruments'
    rates must divide the probe rate (checked before any group runs)."""
    lo, hi = site_extent_m(probes_for(config, scenario), scenario.track.sleeper_spacing_m)
    x0 = scenario.vehicle.start_position_m
    if not x0 <= lo <= x0 + SITE_MAX_AHEAD_M:
        raise ParameterError(
            f"instruments: the site (first instrument at x = {lo:.4g} m) is outside the track of this passage; "
            f"allowed range [{x0:g}, {x0 + SITE_MAX_AHEAD_M:g}] m (from the leading wheel's start, "
            f"vehicle.start_position_m = {x0:g} m, to {SITE_MAX_AHEAD_M:g} m ahead of it)")
    for spec in config.instruments:
        decimation_factor(probe_rate_hz(config, scenario.solver.dt_s), spec.rate_hz, where=rate_key(spec))


def prepare_passage(scenario: Scenario, config: InstrumentConfig) -> PreparedPassage:
    """The site checked, the groups planned and the truth found from the plan (wagon by wagon: the
    whole train's vehicle is not built)."""
    check_site(scenario, config)
    plan = plan_passage(scenario, probes_for(config, scenario), config.probe_every)
    truth = truth_rows(scenario, config, plan)
    return PreparedPassage(scenario, config, plan, truth, truth_csv(truth))
