"""Hardware adapters by name: the `calbench.hardware` entry-point group (FORMATS.md).

An adapter is a factory `open_adapter(role, settings) -> Robot | StereoCamera`, role "robot" or
"camera", settings the adapter's own keys from the site configuration (hardware/site.py). A
site adds its own robots and cameras by shipping a package with an entry point, e.g. in its
pyproject.toml:

    [project.entry-points."calbench.hardware"]
    acme-arm = "acme_calbench.arm:open_adapter"

The simulator `sim` is always there, even when the package metadata is missing.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from importlib.metadata import entry_points
from typing import Any

from calbench.errors import HardwareError, InvalidInputError
from calbench.hardware.protocols import Robot, StereoCamera

GROUP = "calbench.hardware"
ROLES = ("robot", "camera")
_BUILTIN = {"sim": "calbench.hardware.sim:open_adapter"}

Factory = Callable[[str, Mapping[str, Any]], Robot | StereoCamera]


def adapter_targets() -> dict[str, str]:
    """Every known adapter name and the `module:function` its factory lives at."""
    found = dict(_BUILTIN)
    found.update({ep.name: ep.value for ep in entry_points(group=GROUP)})
    return dict(sorted(found.items()))


def adapter_names() -> list[str]:
    """Sorted names of the known adapters (always including 'sim')."""
    return list(adapter_targets())


def load_factory(name: str) -> Factory:
    """The `open_adapter` factory of adapter `name`.

    Raises InvalidInputError for an unknown name (listing the known ones) and HardwareError
    when the adapter's module cannot be imported (a missing driver package).
    """
    targets = adapter_targets()
    if name not in targets:
        raise InvalidInputError(
            f"unknown hardware adapter '{name}'; known adapters: {', '.join(targets)}"
        )
    module_name, _, attr = targets[name].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise HardwareError(
            f"hardware adapter '{name}' cannot be loaded ({module_name}): {exc}"
        ) from exc
    factory = getattr(module, attr or "open_adapter", None)
    if not callable(factory):
        raise HardwareError(f"hardware adapter '{name}': {targets[name]} is not a factory")
    return factory


def open_adapter(name: str, role: str, settings: Mapping[str, Any] | None = None):
    """Open adapter `name` in `role` ("robot" or "camera") with its `settings`.

    Returns a Robot or a StereoCamera, checked against the protocol of the role.
    """
    if role not in ROLES:
        raise InvalidInputError(f"role must be one of {ROLES}, got {role!r}")
    device = load_factory(name)(role, dict(settings or {}))
    protocol = Robot if role == "robot" else StereoCamera
    if not isinstance(device, protocol):
        raise HardwareError(
            f"hardware adapter '{name}' returned {type(device).__name__} for role '{role}', "
            f"which does not implement the {protocol.__name__} protocol"
        )
    return device


def open_robot(name: str, settings: Mapping[str, Any] | None = None) -> Robot:
    """Open adapter `name` as a Robot."""
    return open_adapter(name, "robot", settings)


def open_camera(name: str, settings: Mapping[str, Any] | None = None) -> StereoCamera:
    """Open adapter `name` as a StereoCamera."""
    return open_adapter(name, "camera", settings)


_MISSING = object()


def setting(
    settings: Mapping[str, Any],
    key: str,
    kind: Callable[[Any], Any],
    default: Any = _MISSING,
    *,
    adapter: str,
) -> Any:
    """settings[key] converted by `kind`, or `default`; InvalidInputError naming the adapter
    and the key when it is missing (no default) or of the wrong type."""
    if key not in settings:
        if default is _MISSING:
            raise InvalidInputError(f"hardware adapter '{adapter}' needs the setting '{key}'")
        return default
    try:
        return kind(settings[key])
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(
            f"hardware adapter '{adapter}': setting '{key}' = {settings[key]!r} is not a valid "
            f"{getattr(kind, '__name__', 'value')}"
        ) from exc
