"""The instrument configuration (msgs_config/instruments.yaml): loading, overrides, checks.

    cfg = load_instruments(None, ["defaults.rate_hz=25000", "instruments.crib_4.noise_std=1e-6"])
    cfg.instruments[0].kind, cfg.instruments[0].rate_hz, cfg.detector.alarm_levels_n

Every error is a `railsim_node.sim.ParameterError` naming the key, like scenario errors.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable

import yaml

from ..config_paths import config_dir
from ..sim import ParameterError
from ..sim.scenario import parse_override

DEFAULT_INSTRUMENTS_FILE = config_dir() / "instruments.yaml"
KINDS = ("shear_bridge", "rail_accelerometer", "sleeper_accelerometer", "load_cell")
MAX_RATE_HZ = 50_000.0
_INSTRUMENT_KEYS = {"name", "kind", "crib", "gauge_offset_m", "x_m", "sleeper", "rate_hz", "filter",
                    "noise_std", "seed"}
_TOP_KEYS = {"section", "defaults", "probe_every", "detector", "topics", "instruments"}


@dataclass(frozen=True)
class FilterSpec:
    """Butterworth low-pass of `order` at cutoff_ratio x the instrument's output rate."""

    order: int = 8
    cutoff_ratio: float = 0.4


@dataclass(frozen=True)
class InstrumentSpec:
    name: str
    kind: str
    rate_hz: float
    filter: FilterSpec | None
    noise_std: float
    seed: int
    crib: int = 0  # shear_bridge: between world sleepers crib and crib + 1
    gauge_offset_m: float = 0.05  # shear_bridge: gauge distance from each sleeper of the crib
    x_m: float = 0.0  # rail_accelerometer
    sleeper: int = 0  # sleeper_accelerometer, load_cell

    @property
    def units(self) -> tuple[str, ...]:
        return {"shear_bridge": ("N", "1", "1"), "rail_accelerometer": ("m/s^2",),
                "sleeper_accelerometer": ("m/s^2",), "load_cell": ("N",)}[self.kind]

    @property
    def channels(self) -> tuple[str, ...]:
        return {"shear_bridge": ("load", "shear_strain_left", "shear_strain_right"),
                "rail_accelerometer": ("acceleration_up",), "sleeper_accelerometer": ("acceleration_up",),
                "load_cell": ("force",)}[self.kind]

    @property
    def noise_unit(self) -> str:
        return "1" if self.kind == "shear_bridge" else self.units[0]


@dataclass(frozen=True)
class SectionSpec:
    first_moment_m3: float = 2.70e-4
    web_thickness_m: float = 0.018
    calibration_n_per_strain: float | None = None


@dataclass(frozen=True)
class DetectorSpec:
    alarm_levels_n: tuple[float, ...] = (350e3, 400e3)
    edge_margin_m: float = 0.06


@dataclass(frozen=True)
class TopicsSpec:
    prefix: str = "/railsim/instruments"
    qos: dict = field(default_factory=dict)  # reliability, durability, history, depth (checked)


@dataclass(frozen=True)
class InstrumentConfig:
    instruments: tuple[InstrumentSpec, ...]
    section: SectionSpec
    detector: DetectorSpec
    topics: TopicsSpec
    probe_every: int = 1
    source: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["instruments"] = [{k: v for k, v in asdict(i).items()} for i in self.instruments]
        return d


def read_yaml_mapping(path: Path, what: str, load=yaml.safe_load) -> dict:
    """A YAML file holding a mapping (instruments, sweeps) read with `load`; errors name `what`
    and the file."""
    try:
        data = load(Path(path).read_text())
    except OSError as exc:
        raise ParameterError(f"{what} {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"{what} {path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ParameterError(f"{what} {path}: expected a mapping at the top")
    return data


def apply_instrument_overrides(data: dict, overrides: Iterable[str]) -> dict:
    """Dotted KEY=VALUE overrides; a list of mappings is indexed by position or by `name`."""
    data = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for i, part in enumerate(path):
            last = i == len(path) - 1
            where = ".".join(path[:i + 1])
            if isinstance(node, list):
                idx = next((j for j, item in enumerate(node) if isinstance(item, dict) and item.get("name") == part), None)
                if idx is None and part.lstrip("-").isdigit() and -len(node) <= int(part) < len(node):
                    idx = int(part)
                if idx is None:
                    raise ParameterError(f"{where}: no instrument named {part!r} (and not a list index)")
                if last:
                    node[idx] = value
                else:
                    node = node[idx]
                continue
            if not isinstance(node, dict):
                raise ParameterError(f"{where}: unknown key")
            if last:
                node[part] = value
            else:
                if part not in node:
                    if i == 0 and part not in _TOP_KEYS:
                        raise ParameterError(f"{where}: unknown key")
                    node[part] = {}
                node = node[part]
    return data


def _number(where: str, v, lo: float | None = None, hi: float | None = None, *, integer=False, lo_open=False):
    ok_type = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok_type:
        raise ParameterError(f"{where}: {v!r} is not a {'whole number' if integer else 'number'}")
    if lo is not None and (v <= lo if lo_open else v < lo) or hi is not None and v > hi:
        left = "(" if lo_open else "["
        raise ParameterError(f"{where}: {v!r} is outside the allowed range {left}{lo if lo is not None else '-inf'}, "
                             f"{hi if hi is not None else 'inf'}]")
    return int(v) if integer else float(v)


def _filter(where: str, f) -> FilterSpec | None:
    if f is None or f in ("none", False):
        return None
    if not isinstance(f, dict) or set(f) - {"order", "cutoff_ratio"}:
        raise ParameterError(f"{where}: expected null or {{order, cutoff_ratio}}, got {f!r}")
    return FilterSpec(order=_number(f"{where}.order", f.get("order", 8), 1, 20, integer=True),
                      cutoff_ratio=_number(f"{where}.cutoff_ratio", f.get("cutoff_ratio", 0.4), 0.0, 0.5, lo_open=True))


_QOS_CHOICES = {"reliability": ("reliable", "best_effort"), "durability": ("volatile", "transient_local"),
                "history": ("keep_last", "keep_all")}


def _qos(q) -> dict:
    """The data topics' QoS, checked here (the ROS layer builds the profile from it)."""
    if not isinstance(q, dict):
        raise ParameterError(f"topics.qos: {q!r} is not a mapping")
    out = {"reliability": "reliable", "durability": "volatile", "history": "keep_last", "depth": 1000}
    for key, value in q.items():
        if key == "depth":
            out[key] = _number("topics.qos.depth", value, 1, 10**6, integer=True)
        elif key in _QOS_CHOICES:
            if value not in _QOS_CHOICES[key]:
                raise ParameterError(f"topics.qos.{key}: {value!r} is not one of {', '.join(_QOS_CHOICES[key])}")
            out[key] = value
        else:
            raise ParameterError(f"topics.qos.{key}: unknown key (known: depth, {', '.join(_QOS_CHOICES)})")
    return out


def config_from_data(data: dict, source: str = "") -> InstrumentConfig:
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ParameterError(f"{sorted(unknown)[0]}: unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    sec = data.get("section") or {}
    cal = sec.get("calibration_n_per_strain")
    section = SectionSpec(
        first_moment_m3=_number("section.first_moment_m3", sec.get("first_moment_m3", 2.70e-4), 0.0, 1e-2, lo_open=True),
        web_thickness_m=_number("section.web_thickness_m", sec.get("web_thickness_m", 0.018), 0.0, 0.2, lo_open=True),
        calibration_n_per_strain=None if cal is None else _number("section.calibration_n_per_strain", cal, 0.0,
                                                                   lo_open=True))
    det = data.get("detector") or {}
    levels = det.get("alarm_levels_n", [350e3, 400e3])
    if not isinstance(levels, (list, tuple)):
        raise ParameterError(f"detector.alarm_levels_n: {levels!r} is not a list")
    detector = DetectorSpec(
        alarm_levels_n=tuple(sorted(_number(f"detector.alarm_levels_n[{i}]", v, 0.0, lo_open=True)
                                    for i, v in enumerate(levels))),
        edge_margin_m=_number("detector.edge_margin_m", det.get("edge_margin_m", 0.06), 0.0, 0.2))
    top = data.get("topics") or {}
    prefix = top.get("prefix", "/railsim/instruments")
    if not isinstance(prefix, str) or not prefix.startswith("/"):
        raise ParameterError(f"topics.prefix: {prefix!r} must be an absolute topic name")
    topics = TopicsSpec(prefix=prefix.rstrip("/"), qos=_qos(top.get("qos") or {}))
    defaults = data.get("defaults") or {}
    items = data.get("instruments") or []
    if not isinstance(items, list):
        raise ParameterError("instruments: expected a list")
    out, names = [], set()
    for i, raw in enumerate(items):
        if not isinstance(raw, dict):
            raise ParameterError(f"instruments[{i}]: expected a mapping")
        item = {**defaults, **raw}
        name = item.get("name")
        where = f"instruments.{name or i}"
        bad = set(item) - _INSTRUMENT_KEYS
        if bad:
            raise ParameterError(f"{where}.{sorted(bad)[0]}: unknown key")
        if not isinstance(name, str) or not name or "/" in name or name in names:
            raise ParameterError(f"instruments[{i}].name: {name!r} must be a unique name without '/'")
        names.add(name)
        kind = item.get("kind")
        if kind not in KINDS:
            raise ParameterError(f"{where}.kind: {kind!r} is not one of {', '.join(KINDS)}")
        kw = dict(name=name, kind=kind,
                  rate_hz=_number(f"{where}.rate_hz", item.get("rate_hz", MAX_RATE_HZ), 0.0, MAX_RATE_HZ, lo_open=True),
                  filter=_filter(f"{where}.filter", item.get("filter", {"order": 8, "cutoff_ratio": 0.4})),
                  noise_std=_number(f"{where}.noise_std", item.get("noise_std", 0.0), 0.0),
                  seed=_number(f"{where}.seed", item.get("seed", 0), 0, integer=True))
        need = {"shear_bridge": "crib", "rail_accelerometer": "x_m", "sleeper_accelerometer": "sleeper",
                "load_cell": "sleeper"}[kind]
        if need not in item:
            raise ParameterError(f"{where}.{need}: a {kind} needs its position `{need}`")
        if kind == "shear_bridge":
            kw["crib"] = _number(f"{where}.crib", item["crib"], integer=True)
            kw["gauge_offset_m"] = _number(f"{where}.gauge_offset_m", item.get("gauge_offset_m", 0.05), 0.0, 0.25,
                                           lo_open=True)
        elif kind == "rail_accelerometer":
            kw["x_m"] = _number(f"{where}.x_m", item["x_m"])
        else:
            kw["sleeper"] = _number(f"{where}.sleeper", item["sleeper"], integer=True)
        out.append(InstrumentSpec(**kw))
    return InstrumentConfig(tuple(out), section, detector, topics,
                            probe_every=_number("probe_every", data.get("probe_every", 1), 1, 1000, integer=True),
                            source=source)


def load_instruments(path: str | Path | None = None, overrides: Iterable[str] = ()) -> InstrumentConfig:
    """Load an instruments file (msgs_config/instruments.yaml by default) with KEY=VALUE overrides."""
    p = Path(path) if path else DEFAULT_INSTRUMENTS_FILE
    return config_from_data(apply_instrument_overrides(read_yaml_mapping(p, "instruments file"), overrides), source=str(p))
