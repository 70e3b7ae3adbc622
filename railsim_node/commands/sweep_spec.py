"""Sweep files (`railsim simulate --sweep FILE`): a grid and/or a list of scenario cases.

    name: flats_and_speeds        # output folder sweeps/<name> unless --out
    scenario: null                # base scenario file (null: the paper's case)
    set: [solver.dt_s=1e-5]       # overrides for every case (as --set)
    instruments: default          # null: none; default: msgs_config/instruments.yaml; or a file
    instrument_set: []            # overrides of the instruments (as --instrument-set)
    record: true                  # one MCAP recording per case
    grid:                         # every combination of these values ...
      vehicle.speed_kmh: [60, 100]
      wheel.flats: [[], [{length_m: 0.05, angle_deg: 0.0, shape: sharp}]]
    cases:                        # ... for each of these cases (a list of KEY: value mappings)
      - {name: light, vehicle.car_body_mass_kg: 6000}

A key is any scenario key (as --set), also a dotted one into a block (`train.wheel_flats.seed`,
`train.wheel_flats.length_m.median`, `track.pad.stiffness_n_m`): so a train's flats and loads,
drawn from seeded distributions, vary per case (msgs_config/sweeps/labelled_passages.yaml).
Numbers read as in a scenario file (7e7 is a number). A train case's passage is prepared here
too, so what only a passage refuses (track.gap_sleepers) stops the sweep before anything runs.
Relative file names are taken from the sweep file's folder first, then from the current one.
Each case gets a stable id, NNNN-<hash of what it runs>: an edited case is a new case, so a
resumed sweep never mistakes an old result for it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import asdict, dataclass
from pathlib import Path

from ..instruments.config import DEFAULT_INSTRUMENTS_FILE, InstrumentConfig, load_instruments, read_yaml_mapping
from ..passage.prepare import prepare_passage
from ..sim import ParameterError, load_scenario
from ..sim.scenario import yaml_load

TOP_KEYS = {"name", "scenario", "set", "instruments", "instrument_set", "record", "grid", "cases"}
DEFAULT_INSTRUMENTS = "default"


@dataclass(frozen=True)
class Case:
    """One scenario of a sweep, everything a worker needs (plain data: it is pickled)."""

    id: str
    index: int
    name: str
    params: dict  # the swept keys and their values
    scenario: str | None
    overrides: tuple[str, ...]
    instruments: str | None
    instrument_set: tuple[str, ...]
    recording: str | None  # final MCAP path, or None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Sweep:
    name: str
    out_dir: Path
    cases: tuple[Case, ...]
    param_keys: tuple[str, ...]  # every swept key, in order of first appearance


def _resolve(where: str, value, base: Path) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ParameterError(f"sweep {where}: {value!r} must be a file name or null")
    p = Path(value)
    for cand in ((p,) if p.is_absolute() else (base / p, p)):
        if cand.is_file():
            return str(cand.resolve())
    raise ParameterError(f"sweep {where}: file {value} not found (looked beside the sweep file and here)")


def _string_list(where: str, value) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list) or not all(isinstance(v, str) and "=" in v for v in value):
        raise ParameterError(f"sweep {where}: expected a list of KEY=VALUE strings, got {value!r}")
    return tuple(value)


def _grid_points(grid) -> list[dict]:
    if grid is None:
        return [{}]
    if not isinstance(grid, dict) or not grid:
        raise ParameterError("sweep grid: expected a mapping KEY: [values, ...]")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ParameterError(f"sweep grid.{key}: expected a non-empty list of values")
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def _case_list(cases) -> list[tuple[str, dict]]:
    if cases is None:
        return [("", {})]
    if not isinstance(cases, list) or not cases:
        raise ParameterError("sweep cases: expected a non-empty list of mappings")
    out = []
    for i, c in enumerate(cases):
        if not isinstance(c, dict):
            raise ParameterError(f"sweep cases[{i}]: expected a mapping KEY: value")
        c = dict(c)
        name = c.pop("name", "")
        if not isinstance(name, str):
            raise ParameterError(f"sweep cases[{i}].name: {name!r} must be a string")
        out.append((name, c))
    return out


def _override(key: str, value) -> str:
    return f"{key}={json.dumps(value)}"  # JSON is YAML: the scenario loader parses it back exactly


def _case_id(index: int, payload: dict) -> str:
    digest = hashlib.sha1(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:8]
    return f"{index:04d}-{digest}"


def _check_case(scenario: str | None, overrides: tuple[str, ...], site: InstrumentConfig) -> None:
    """The case's scenario, and for a train its passage (what only a passage refuses, such as
    track.gap_sleepers, or a site off its track), as the worker will build them."""
    sc = load_scenario(scenario, overrides)
    if sc.train.layout == "train":
        prepare_passage(sc, site)


def load_sweep(path: Path, out_dir: Path | None = None) -> Sweep:
    """Read, expand and check a sweep file (every case's scenario is built and checked here, so
    a bad value stops the sweep before anything runs)."""
    data = read_yaml_mapping(path, "--sweep", load=yaml_load)  # 7e7 a number, as in a scenario file
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise ParameterError(f"sweep {sorted(unknown)[0]}: unknown key (known: {', '.join(sorted(TOP_KEYS))})")
    base = Path(path).resolve().parent
    name = data.get("name") or Path(path).stem
    if not isinstance(name, str) or "/" in name:
        raise ParameterError(f"sweep name: {name!r} must be a name without '/'")
    out_dir = Path(out_dir) if out_dir is not None else Path("sweeps") / name
    recordings_dir = (out_dir / "recordings").resolve()
    scenario = _resolve("scenario", data.get("scenario"), base)
    inst = data.get("instruments")
    if inst == DEFAULT_INSTRUMENTS:
        inst = str(DEFAULT_INSTRUMENTS_FILE)
    else:
        inst = _resolve("instruments", inst, base)
    inst_set = _string_list("instrument_set", data.get("instrument_set"))
    # checked once, here; a train case without instruments runs past the default site
    site = load_instruments(inst, inst_set) if inst is not None else load_instruments(None)
    base_set = _string_list("set", data.get("set"))
    record = data.get("record", True)
    if not isinstance(record, bool):
        raise ParameterError(f"sweep record: {record!r} must be true or false")
    cases, keys = [], []
    for (case_name, case_params), point in itertools.product(_case_list(data.get("cases")),
                                                             _grid_points(data.get("grid"))):
        params = {**case_params, **point}
        overrides = base_set + tuple(_override(k, v) for k, v in params.items())
        index = len(cases)
        payload = {"scenario": scenario, "overrides": overrides, "instruments": inst, "instrument_set": inst_set}
        case_id = _case_id(index, payload)
        try:
            _check_case(scenario, overrides, site)
        except ParameterError as exc:
            raise ParameterError(f"sweep case {index} ({case_name or params}): {exc}") from None
        keys += [k for k in params if k not in keys]
        cases.append(Case(case_id, index, case_name, params, scenario, overrides, inst, inst_set,
                          str(recordings_dir / f"{case_id}.mcap") if record else None))
    return Sweep(name, out_dir, tuple(cases), tuple(keys))
