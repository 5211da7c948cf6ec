"""The planner registry: built-in names, installed plugins and planner references.

A planner is named in one of four ways (``make_planner`` and ``bench.trial --planner`` accept
each):

- a built-in name: ``raibert``, ``quadsdk``, ``residual`` (``PLANNERS``; the residual
  planner's factory lives in policies and is imported only when it is asked for, so this
  package never imports policies) or a variant of one (``VARIANTS``: ``residual_100hz``);
  a grid runs ``DEFAULT_PLANNERS`` when it names none;
- the name of an installed plugin: a distribution that declares an entry point in the
  ``stepbench.planners`` group, e.g. in its pyproject.toml::

      [project.entry-points."stepbench.planners"]
      lookahead = "my_package.planners:LookaheadPlanner"

- ``package.module:ClassName``: any importable module;
- ``path/to/file.py:ClassName``: a Python file (docs/add_a_planner.md).

The object named is a factory, usually a FootstepPlanner subclass, called with the planner
options (``checkpoint=`` for learned planners, nothing otherwise).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

from planners.base import FootstepPlanner
from planners.exceptions import PlannerError
from planners.quadsdk import QuadSDKPlanner
from planners.raibert import RaibertPlanner
from sim.exceptions import ConfigError

ENTRY_POINT_GROUP = "stepbench.planners"
"""Entry-point group of installed planner plugins."""

PLANNERS: dict[str, Callable[..., FootstepPlanner] | str] = {
    "raibert": RaibertPlanner,
    "quadsdk": QuadSDKPlanner,
    "residual": "policies.residual:planner_from_checkpoint",
}
"""Built-in planners: a factory, or a ``module:attribute`` reference imported on first use."""
VARIANTS: dict[str, str] = {
    "residual_100hz": "policies.residual:planner_every_plan",
}
"""Named variants of a built-in, valid wherever a planner is named: ``residual_100hz``, the
residual planner asking its policy at every planner call (policies.residual.planner_every_plan)
instead of once per the policy's training period."""
LEARNED_PLANNERS = ("residual", "residual_100hz")
"""Planners that take a `checkpoint=` argument."""
DEFAULT_PLANNERS = ("raibert", "quadsdk", "residual_100hz")
"""A grid's planners when none are named (`make bench`, `make heldout`, `make calibrate`):
the two baselines and the residual as it is shipped, asked at every planner call (chosen on
validation seeds, docs/training.md). ``residual``, the same checkpoint asked once per its
0.05 s training period, is run by naming it."""
DEFAULT_LEARNED = next(p for p in DEFAULT_PLANNERS if p in LEARNED_PLANNERS)
"""The learned planner of the default set (bench.verdict's default)."""


def is_reference(name: str) -> bool:
    """True for ``module:Class`` and ``file.py:Class`` names."""
    return ":" in name


_PLUGINS: dict[tuple[str, ...], tuple[str, ...]] = {}
"""plugin_names per sys.path (reading every distribution's metadata costs ~10 ms a call, and
every trial validates its planner's name)."""


def plugin_names() -> tuple[str, ...]:
    """Names of the installed ``stepbench.planners`` entry points (read once per sys.path)."""
    key = tuple(sys.path)
    names = _PLUGINS.get(key)
    if names is None:
        names = tuple(sorted(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)))
        _PLUGINS.clear()
        _PLUGINS[key] = names
    return names


def planner_names() -> tuple[str, ...]:
    """Every planner name that resolves without a reference: built-ins, then plugins."""
    named = (*PLANNERS, *VARIANTS)
    return named + tuple(n for n in plugin_names() if n not in named)


def display_name(name: str) -> str:
    """A short name for ids and tables: the class name of a reference, else the name."""
    return name.rsplit(":", 1)[1] if is_reference(name) else name


def load_reference(ref: str) -> Any:
    """The object ``module:attr`` or ``path/to/file.py:attr`` names. Raises ConfigError."""
    target, _, attr = ref.rpartition(":")
    if not target or not attr:
        raise ConfigError(f"planner reference {ref!r}: expected module:Name or file.py:Name")
    try:
        if target.endswith(".py"):
            module = _import_file(Path(target))
        else:
            module = importlib.import_module(target)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - a plugin that fails to import is bad input
        raise ConfigError(
            f"planner reference {ref!r}: cannot import {target} ({type(exc).__name__}: {exc})"
        ) from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"planner reference {ref!r}: {target} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"planner reference {ref!r}: {attr} is not callable")
    return obj


def _import_file(path: Path) -> Any:
    path = path.expanduser().resolve()
    if not path.is_file():
        raise ConfigError(f"planner file {path}: no such file")
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:8]
    mod_name = f"_stepbench_planner_{path.stem}_{digest}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    spec = importlib.util.spec_from_file_location(mod_name, path)
    if spec is None or spec.loader is None:
        raise ConfigError(f"planner file {path}: not a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[mod_name]
        raise
    return module


def planner_factory(name: str) -> Callable[..., FootstepPlanner]:
    """The factory of planner ``name`` (any of the four forms). Raises ConfigError."""
    if name in PLANNERS:
        f = PLANNERS[name]
        return load_reference(f) if isinstance(f, str) else f
    if name in VARIANTS:
        return load_reference(VARIANTS[name])
    if is_reference(name):
        return load_reference(name)
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            try:
                return ep.load()
            except Exception as exc:  # noqa: BLE001 - a broken plugin is bad input
                raise ConfigError(
                    f"planner plugin {name!r} ({ep.value}): cannot load "
                    f"({type(exc).__name__}: {exc})"
                ) from None
    raise ConfigError(
        f"unknown planner {name!r}; valid planners: {', '.join(planner_names())}, "
        "or package.module:ClassName, or path/to/file.py:ClassName"
    )


def make_planner(name: str, **cfg: Any) -> FootstepPlanner:
    """Planner by name (built-in, plugin or reference); unknown names list the valid ones.

    A factory that raises (other than a ConfigError) is the planner's error: PlannerError,
    which a benchmark trial records as outcome ``planner_error``."""
    factory = planner_factory(name)
    try:
        planner = factory(**cfg)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - a planner whose constructor fails
        raise PlannerError(
            f"planner {name!r} could not be built: {type(exc).__name__}: {exc}"
        ) from exc
    for method in ("plan", "reset"):
        if not callable(getattr(planner, method, None)):
            raise PlannerError(
                f"planner {name!r}: {type(planner).__name__} has no {method}() method "
                "(subclass planners.base.FootstepPlanner)"
            )
    return planner


__all__ = [
    "ENTRY_POINT_GROUP",
    "LEARNED_PLANNERS",
    "VARIANTS",
    "DEFAULT_LEARNED",
    "DEFAULT_PLANNERS",
    "PLANNERS",
    "display_name",
    "is_reference",
    "load_reference",
    "make_planner",
    "planner_factory",
    "planner_names",
    "plugin_names",
]
