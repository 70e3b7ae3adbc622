"""The node's parameters: names, descriptions, ranges, and how they map onto the scenario.

Physical parameters default to the scenario file's values (after `scenario_set`), so
`ros2 param get /railsim_node speed_kmh` shows what the simulation runs with. They map onto
scenario keys (`SCENARIO_KEYS`) and are checked by the core (railsim_node.sim.ParameterError
names the key and its allowed range)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import yaml

from ..sim import ParameterError, Scenario, load_scenario
from ..sim.params import to_dict

def scenario_range(key: str) -> tuple[float, float]:
    """[lo, hi] of a numeric scenario key, read from its field's metadata in sim/params (the one
    place the ranges are written). The node declares closed ranges (rclpy's FloatingPointRange);
    an open lower end such as speed's (0, 500] is then refused by the core, with its own message."""
    node = Scenario()
    *parents, name = key.split(".")
    for part in parents:
        node = getattr(node, part)
    lo, hi, _ = next(f for f in dataclasses.fields(node) if f.name == name).metadata["range"]
    return (-math.inf if lo is None else float(lo), math.inf if hi is None else float(hi))


def _physical(key: str, description: str) -> tuple[str, str, tuple[float, float], str]:
    return (key, "float", scenario_range(key), description)


# parameter -> (scenario key, value kind: float | yaml, range [lo, hi] or None, description)
SCENARIO_KEYS: dict[str, tuple[str, str, tuple[float, float] | None, str]] = {
    "speed_kmh": _physical("vehicle.speed_kmh", "train speed, km/h (above 0)"),
    "flats": ("wheel.flats", "yaml", None,
              "wheel flats as a YAML list, e.g. '[{length_m: 0.1, angle_deg: 0.0, shape: sharp}]'; '[]' = round wheel"),
    "irregularities": ("track.irregularities", "yaml", None,
                       "rail surface defects as a YAML list, e.g. "
                       "'[{type: dip, position_m: 3.0, length_m: 0.3, depth_m: 1.0e-3}]'"),
    "car_body_mass_kg": _physical("vehicle.car_body_mass_kg", "1/8 car body mass, kg: sets the static wheel load"),
    "contact_mass_kg": _physical("vehicle.contact_mass_kg",
                                 "contact mass m_bg1 under the wheel spring, kg (0 = wheelset in contact)"),
    "dt_s": _physical("solver.dt_s", "solver time step, s (paper: 1e-6)"),
    "duration_s": _physical("solver.duration_s", "simulated time to run, s; 0 = until stopped"),
    "output_rate_hz": _physical("output.rate_hz", "sample rate of the sample topics, Hz (sim time)"),
    "field_rate_hz": _physical("output.field_rate_hz",
                               "rate of whole-track snapshots (rail/sleeper profile, markers), Hz; 0 = none"),
}

# Parameters that only take effect when the Simulation is rebuilt (at the next reset).
REBUILD = set(SCENARIO_KEYS) - {"duration_s"}

STARTUP_ONLY = {"scenario_file", "scenario_set", "topic_map", "instruments_file", "workers", "record_path",
                "record_topics", "record_compression", "record_split_size_mb", "record_split_duration_s",
                "record_flush_interval_s", "rerun", "rerun_path", "rerun_url", "rerun_bind",
                "rerun_scale", "rerun_calm_every"}

DEFAULT_RECORD_PATH = "recordings/{scenario}-{utc}.mcap"
WORKERS_RANGE = (1, 64)  # processes computing a train passage's groups ahead


@dataclass(frozen=True)
class NodeSetting:
    name: str
    default: object
    description: str
    range: tuple[float, float] | None = None
    integer: bool = False


NODE_SETTINGS = [
    NodeSetting("scenario_file", "", "scenario YAML (msgs_config/scenarios/*.yaml); '' = the paper's case (start-up only)"),
    NodeSetting("scenario_set", "", "extra scenario overrides KEY=VALUE separated by ';', e.g. "
                                    "'solver.newton_tol_m=1e-10; track.window_sleepers=40' (start-up only)"),
    NodeSetting("real_time_factor", 1.0, "simulated seconds per wall second; 0 = as fast as possible", (0.0, 1e4)),
    NodeSetting("chunk_period_s", 0.1, "wall period of one stepping chunk, s (messages go out in per-chunk batches)",
                (0.01, 0.5)),
    NodeSetting("start_paused", False, "start paused (~/resume or ~/step to go), e.g. until subscribers are up"),
    NodeSetting("exit_on_done", True, "exit (code 0) when duration_s is reached; false: stay up, paused"),
    NodeSetting("exit_ack_timeout_s", 5.0, "at the end (exit_on_done), wait at most this long for reliable "
                                           "subscribers to acknowledge the last messages, s; 0 = do not wait",
                (0.0, 3600.0)),
    NodeSetting("topic_map", "", "topic map YAML; '' = msgs_config/topics.yaml (start-up only)"),
    NodeSetting("instruments_file", "", "wayside instruments YAML (e.g. msgs_config/instruments.yaml): their "
                                        "topics under /railsim/instruments; '' = none (start-up only)"),
    NodeSetting("workers", 1, "a train passage (train.layout train): local processes computing its wheel groups "
                           "ahead, [1, 64] (never the node's own process: it would stall the timer; start-up only)",
                WORKERS_RANGE),
    NodeSetting("record_path", DEFAULT_RECORD_PATH,
                "MCAP recording of every published topic; {scenario} and {utc} are filled in; "
                "'' = no recording (start-up only)"),
    NodeSetting("record_topics", "", "comma-separated topics to record; '' = all (start-up only)"),
    NodeSetting("record_compression", "zstd", "zstd | lz4 | none (start-up only)"),
    NodeSetting("record_split_size_mb", 0.0, "start a new file after this many MB (with rerun=save alone the .rrd "
                                             "splits with it); 0 = never", (0.0, 1e6)),
    NodeSetting("record_split_duration_s", 0.0, "start a new file after this much sim time, s (with rerun=save alone "
                                                "the .rrd splits with it); 0 = never", (0.0, 1e7)),
    NodeSetting("record_flush_interval_s", 1.0,
                "sim time between flushed chunks, s (bounds the loss after a crash)", (0.001, 1e4)),
    NodeSetting("rerun", "save", "rerun 3D view: off | save | spawn | connect | serve, combined with ',' "
                                 "(e.g. 'spawn,save'); save (an .rrd beside the recording) is the headless "
                                 "default (start-up only)"),
    NodeSetting("rerun_path", "", "the .rrd file for rerun=save; '' = the recording's name with .rrd "
                                  "(or recordings/<scenario>-<utc>.rrd without a recording)"),
    NodeSetting("rerun_url", "", "viewer URL for rerun=connect; '' = rerun+http://127.0.0.1:9876/proxy"),
    NodeSetting("rerun_bind", "127.0.0.1:9876", "HOST:PORT where rerun=spawn's viewer and rerun=serve's gRPC "
                                               "server listen (0.0.0.0:9876 = every interface)"),
    NodeSetting("rerun_scale", 50.0, "exaggeration of vertical displacements and wheel out-of-roundness in the "
                                     "rerun scene", (0.1, 1e4)),
    NodeSetting("rerun_calm_every", 1, "rerun scene: away from impacts log only every n-th track snapshot "
                                       "(1 = all; within 5 ms of an impact always all)"),
]


def split_set(text: str) -> list[str]:
    return [p.strip() for p in str(text).split(";") if p.strip()]


def scenario_defaults(scenario) -> dict[str, object]:
    """Values of the physical parameters in a scenario (as parameter values)."""
    data = to_dict(scenario)
    out = {}
    for name, (key, kind, _, _) in SCENARIO_KEYS.items():
        node = data
        for part in key.split("."):
            node = node[part]
        out[name] = float(node) if kind == "float" else yaml.safe_dump(node, default_flow_style=True,
                                                                        width=10**6).strip()
    return out


def check_value(name: str, value) -> None:
    """Type and range of a physical parameter (rclpy checks doubles; ints slip past it)."""
    key, kind, rng, _ = SCENARIO_KEYS[name]
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ParameterError(f"parameter {name}: {value!r} must be a number in [{rng[0]:g}, {rng[1]:g}]")
        if rng and not rng[0] <= value <= rng[1]:
            raise ParameterError(f"parameter {name}: {value!r} out of range [{rng[0]:g}, {rng[1]:g}]")
    elif not isinstance(value, str):
        raise ParameterError(f"parameter {name}: {value!r} must be a YAML string")


def build_scenario(scenario_file: str, scenario_set: str, values: dict[str, object]):
    """The Scenario the node runs: file, then scenario_set, then the physical parameters."""
    overrides = split_set(scenario_set)
    for name, value in values.items():
        check_value(name, value)
        key, kind, _, _ = SCENARIO_KEYS[name]
        if kind == "float":
            overrides.append(f"{key}={float(value)!r}")
        else:
            try:
                yaml.safe_load(value)
            except yaml.YAMLError:
                raise ParameterError(f"parameter {name}: {value!r} is not valid YAML") from None
            overrides.append(f"{key}={value}")
    return load_scenario(scenario_file or None, overrides)
