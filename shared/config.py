"""Configuration files: TOML decoded into msgspec Structs, every value overridable from the CLI.

Config Structs forbid unknown fields, so a typo is an error rather than a silently ignored
setting, and the error names the file and the field (`$.mesh.lease_ms`). Overrides are
`dotted.key=VALUE` strings with VALUE in TOML syntax (`--set swarm.radius_m=2.5`,
`--set mesh.connect='["tcp/10.0.0.1:7447"]'`); a bare word that is not TOML is taken as a string.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

import msgspec

S = TypeVar("S", bound=msgspec.Struct)


class ConfigError(ValueError):
    """A configuration that cannot be used, with where and why."""


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split `a.b.c=VALUE` into its key path and its TOML-parsed value."""
    key, sep, raw = text.partition("=")
    path = [part.strip() for part in key.split(".")]
    if not sep or not all(path):
        raise ConfigError(f"override {text!r}: expected dotted.key=VALUE")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path, value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Return a copy of `data` with each `dotted.key=VALUE` override set."""
    result: dict[str, Any] = _deep_copy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = result
        for part in path[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ConfigError(f"override {text!r}: {part!r} is not a table")
            node = child
        node[path[-1]] = value
    return result


def _deep_copy(data: dict[str, Any]) -> dict[str, Any]:
    return {k: _deep_copy(v) if isinstance(v, dict) else v for k, v in data.items()}


def load_config(
    config_type: type[S], path: str | Path | None = None, overrides: Iterable[str] = ()
) -> S:
    """Load `path` (optional: defaults only) into `config_type`, then apply overrides."""
    data: dict[str, Any] = {}
    where = "command line"
    if path is not None:
        where = str(path)
        try:
            data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
        except OSError as error:
            raise ConfigError(f"{where}: cannot read: {error.strerror or error}") from error
        except UnicodeDecodeError as error:
            raise ConfigError(f"{where}: not UTF-8 text: {error}") from error
        except tomllib.TOMLDecodeError as error:
            raise ConfigError(f"{where}: invalid TOML: {error}") from error
    data = apply_overrides(data, overrides)
    try:
        return msgspec.convert(data, config_type, strict=False)
    except msgspec.ValidationError as error:
        raise ConfigError(f"{where}: {error}") from error
