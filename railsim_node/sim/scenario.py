"""Scenario files: YAML in, validated `Scenario` out; `--set KEY=VALUE` overrides."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import Iterable, Union, get_args, get_origin, get_type_hints

import yaml

from ..config_paths import config_dir
from .params import ParameterError, Scenario, from_dict, to_dict


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads 1e9 and 206.0e9 as floats (YAML 1.2), not as strings (YAML 1.1)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                   |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                   |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                   |[-+]?\.(?:inf|Inf|INF)
                   |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def yaml_load(text: str):
    return yaml.load(text, Loader=_Loader)

CONFIG_DIR = config_dir()
DEFAULT_SCENARIO_FILE = CONFIG_DIR / "scenarios" / "paper_2014.yaml"


def _read_yaml(path: Path) -> dict:
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ParameterError(f"scenario: cannot read {path}: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"scenario: {path} is not a text (UTF-8) file: byte {exc.start} is not UTF-8") from None
    try:
        data = yaml_load(text)
    except yaml.YAMLError as exc:
        problem = str(exc).replace("\n", " ")
        raise ParameterError(f"scenario: {path} is not valid YAML: {problem}") from None
    if data is None:  # empty, or only comments: refused, since running the default case would be a silent guess
        raise ParameterError(f"scenario: {path}: empty scenario; give the keys to change (e.g. 'vehicle: "
                             f"{{speed_kmh: 80}}'), or '{{}}' or no --scenario for the default {DEFAULT_SCENARIO_FILE.name}")
    if not isinstance(data, dict):
        raise ParameterError(f"scenario: {path} must hold a mapping at its top level, not a {type(data).__name__}")
    return data


def parse_override(text: str) -> tuple[list[str], object]:
    """``a.b.c=VALUE`` -> (['a', 'b', 'c'], VALUE parsed as YAML)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ParameterError(f"--set: {text!r} is not of the form KEY=VALUE")
    try:
        value = yaml_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise ParameterError(f"--set {key}: {raw!r} is not a valid YAML value") from None
    return key.strip().split("."), value


def _block_type(cls: type, name: str) -> type | None:
    """The parameter class field `name` of `cls` holds (an optional one too), None for a value."""
    tp = get_type_hints(cls).get(name)
    if get_origin(tp) is Union:
        tp = next(a for a in get_args(tp) if a is not type(None))
    return tp if dataclasses.is_dataclass(tp) else None


def apply_overrides(data: dict, overrides: Iterable[str]) -> dict:
    """Set nested keys of plain scenario data; unknown keys surface when the scenario is built.
    A dotted key reaches into a block that is null (``train.wheel_flats.seed=3`` turns the draw
    on with its defaults) or that an earlier override gave in part (``train.wheel_flats={share_flat:
    0.5}``): the block's missing keys take their defaults first, as building it would give them."""
    data = to_dict(from_dict(Scenario, data))  # complete the tree so every key exists
    for text in overrides:
        path, value = parse_override(text)
        node, cls = data, Scenario
        for i, part in enumerate(path[:-1]):
            block = _block_type(cls, part)
            child = node.get(part)
            if block is None or not (child is None or isinstance(child, dict)):
                raise ParameterError(f"{'.'.join(path[:i + 1])}: unknown key")
            node[part] = {**to_dict(block()), **(child or {})}
            node, cls = node[part], block
        if path[-1] not in node:
            raise ParameterError(f"{'.'.join(path)}: unknown key")
        node[path[-1]] = value
    return data


def scenario_from_data(data: dict, overrides: Iterable[str] = ()) -> Scenario:
    return from_dict(Scenario, apply_overrides(data, overrides))


def load_scenario(path: str | Path | None = None, overrides: Iterable[str] = ()) -> Scenario:
    """Load a scenario file (the paper's case by default) and apply ``KEY=VALUE`` overrides."""
    data = _read_yaml(Path(path) if path else DEFAULT_SCENARIO_FILE)
    return scenario_from_data(data, overrides)


def scenario_to_yaml(scenario: Scenario) -> str:
    return yaml.safe_dump(to_dict(scenario), sort_keys=False)
