"""The package's layering, read from the source with `ast` (every import statement, also the lazy
ones inside functions; relative imports resolved against the importing module).

    sim          the physics core: numpy/scipy/numba only
    passage      a train's passage as superposed wheel groups (may use sim and instruments)
    recording    MCAP/CDR from topic names, type names and bytes (may use sim)
    ros, viz, instruments, sinks, commands, cli   above them; ros does not use commands (what
                 the node and the command share lives below both: passage, workers.py)

errors.py is below everything (it imports nothing from the package); workers.py (the ordered
in-flight loop of the command's and the node's worker processes) imports nothing from it either,
and the node's worker module only the standard library, workers.py and errors.py (a worker loads
it before its first group). No two command modules import
each other (shared helpers live in commands/__init__.py, view.py's scene arguments, sinks.py)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "railsim_node"
ROOT = Path(__file__).resolve().parents[1] / PACKAGE

FORBIDDEN = {
    "sim": {"ros", "viz", "commands", "recording", "instruments", "cli", "sinks"},
    "recording": {"ros", "viz", "commands", "instruments", "cli", "sinks"},
    "passage": {"ros", "viz", "commands", "recording", "cli", "sinks"},
    "ros": {"commands", "cli"},
    "workers": {"*"},
    "errors": {"*"},
}
# What a worker process imports before its first group: the standard library and these.
WORKER_MODULES = {"railsim_node.ros.passage_workers", "railsim_node.workers", "railsim_node.errors"}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Absolute names of everything `source` (the text of `module`) imports, anywhere in it.
    `from X import name` counts as X.name, since name may be a submodule (`from .. import sinks`)."""
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[:len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return found


def layer_of(name: str) -> str | None:
    """The layer of a railsim_node module name (`railsim_node.ros.messages` -> ros), or None for
    a name outside the package (or the package's own __init__, e.g. __version__)."""
    parts = name.split(".")
    if parts[0] != PACKAGE or len(parts) < 2:
        return None
    top = parts[1]
    if (ROOT / top).is_dir() or (ROOT / f"{top}.py").is_file():
        return top
    return None


def package_imports() -> dict[str, set[str]]:
    return {module_name(p): imported_modules(p.read_text(), module_name(p), _is_package(p))
            for p in sorted(ROOT.rglob("*.py"))}


def test_relative_and_lazy_imports_are_resolved():
    """The reader itself: a lazy relative import inside a function is seen and resolved."""
    source = ("import numpy\nfrom . import blocklu\n\n"
              "def f():\n    from ..ros.messages import MessageBuilder\n    import railsim_node.viz.scene\n")
    found = imported_modules(source, "railsim_node.sim.simulation")
    assert {"numpy", "railsim_node.sim.blocklu", "railsim_node.ros.messages.MessageBuilder",
            "railsim_node.viz.scene"} <= found
    assert {layer_of(n) for n in found} == {None, "sim", "ros", "viz"}
    assert imported_modules("from .. import sinks\n", "railsim_node.commands", is_package=True) \
        == {"railsim_node.sinks"}


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_lower_layers_import_nothing_above_them(layer):
    forbidden = FORBIDDEN[layer]
    modules = {m: imps for m, imps in package_imports().items() if layer_of(m) == layer}
    assert modules, f"no module in layer {layer}"
    wrong = sorted(f"{m} imports {name}" for m, imps in modules.items() for name in imps
                   if (target := layer_of(name)) is not None and target != layer
                   and ("*" in forbidden or target in forbidden))
    assert not wrong, "\n".join(wrong)


@pytest.mark.parametrize("module", sorted(WORKER_MODULES))
def test_the_worker_modules_import_only_the_standard_library(module):
    import sys
    imports = package_imports()[module]
    outside = sorted(n for n in imports if n.split(".")[0] != PACKAGE and n.split(".")[0] not in sys.stdlib_module_names)
    assert not outside, outside
    inside = {n for n in imports if n.split(".")[0] == PACKAGE}
    assert all(any(n == m or n.startswith(m + ".") for m in WORKER_MODULES) for n in inside), sorted(inside)


def test_no_two_command_modules_import_each_other():
    imports = package_imports()
    commands = {m for m in imports if m.startswith(f"{PACKAGE}.commands.")}

    def uses(a: str, b: str) -> bool:
        return any(name == b or name.startswith(b + ".") for name in imports[a])

    both = sorted(f"{a} <-> {b}" for a in commands for b in commands if a < b and uses(a, b) and uses(b, a))
    assert not both, both
    assert not any(uses(m, f"{PACKAGE}.cli") for m in commands), "a command module imports cli.py"


def test_every_exception_class_of_the_package_derives_from_one_base():
    """Each `class XError(...)` in the package derives from errors.RailsimError and keeps its
    standard base (so `except ValueError` callers of ParameterError still work)."""
    import importlib

    from railsim_node.errors import RailsimError

    classes = {}
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and node.name.endswith("Error") and node.name != "RailsimError":
                classes[node.name] = module_name(path)
    assert len(classes) >= 8, classes
    for name, module in classes.items():
        cls = getattr(importlib.import_module(module), name)
        assert issubclass(cls, RailsimError), f"{module}.{name}"
        standard = set(cls.__mro__) - set(RailsimError.__mro__) - {cls}  # e.g. {ValueError}
        assert standard, f"{module}.{name} has no standard base besides RailsimError"
    from railsim_node.sim import ParameterError
    assert issubclass(ParameterError, ValueError)
