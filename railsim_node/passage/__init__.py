"""A train's passage over a wayside site as independently simulated wheel groups, superposed
(plan.py: the groups and their time offsets; run.py: running and superposing them). Physics and
instruments only: no ROS, no MCAP, no rerun."""

from .plan import (PassagePlan, WheelGroup, decay_length_m, impact_influence_length_m, influence_length_m,
                   plan_passage)
from .run import GroupResult, GroupTask, Passage, PassageResult, compare, run_coupled, run_group

__all__ = ["GroupResult", "GroupTask", "Passage", "PassagePlan", "PassageResult", "WheelGroup", "compare",
           "decay_length_m", "impact_influence_length_m", "influence_length_m", "plan_passage", "run_coupled",
           "run_group"]
