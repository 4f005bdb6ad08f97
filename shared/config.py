"""Configuration files: TOML decoded into msgspec Structs, every value overridable from the CLI.

Config Structs forbid unknown fields, so a typo is an error rather than a silently ignored
setting, and the error names the file and the field (`$.mesh.lease_ms`). Overrides are
`dotted.key=VALUE` strings with VALUE in TOML syntax (`--set swarm.radius_m=2.5`,
`--set mesh.connect='["tcp/10.0.0.1:7447"]'`); a bare word that is not TOML is taken as a string.

Hostile files are errors too, never tracebacks: a file larger than `MAX_CONFIG_BYTES` is not
read, tables nested deeper than the parser's recursion limit (`a = [[[[…` 100 000 deep) give a
`ConfigError`, and so does running out of memory while decoding (`parse_toml`, used by every
TOML loader: configs, missions, scenarios, fleet files).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

import msgspec

S = TypeVar("S", bound=msgspec.Struct)


MAX_CONFIG_BYTES = 16 * 1024 * 1024
"""Largest TOML file read (configs, missions and scenarios are a few kB)."""


class ConfigError(ValueError):
    """A configuration that cannot be used, with where and why."""


def parse_toml(text: str, where: str) -> dict[str, Any]:
    """Decode TOML; every way a hostile text fails is a `ConfigError` naming `where`."""
    try:
        return loads_bounded(text, where)
    except tomllib.TOMLDecodeError as error:
        raise ConfigError(f"{where}: invalid TOML: {error}") from error


def loads_bounded(text: str, where: str) -> dict[str, Any]:
    """tomllib, with its resource failures (size, depth, memory) as `ConfigError`; a syntax
    error stays a `tomllib.TOMLDecodeError` for callers with their own wording."""
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{where}: {len(text)} characters, more than {MAX_CONFIG_BYTES}")
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{where}: invalid TOML: nested too deeply") from None
    except MemoryError:
        raise ConfigError(f"{where}: out of memory while decoding the TOML") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read and decode a TOML file (size-checked before reading); errors name the file."""
    return parse_toml(read_text(path), str(path))


def read_text(path: str | Path) -> str:
    """A text file of at most `MAX_CONFIG_BYTES`, UTF-8; errors are `ConfigError`s."""
    where = str(path)
    try:
        size = Path(path).stat().st_size
        if size > MAX_CONFIG_BYTES:
            raise ConfigError(f"{where}: {size} bytes, more than {MAX_CONFIG_BYTES}")
        return Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise ConfigError(f"{where}: cannot read: {error.strerror or error}") from error
    except UnicodeDecodeError as error:
        raise ConfigError(f"{where}: not UTF-8 text: {error}") from error


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split `a.b.c=VALUE` into its key path and its TOML-parsed value."""
    key, sep, raw = text.partition("=")
    path = [part.strip() for part in key.split(".")]
    if not sep or not all(path):
        raise ConfigError(f"override {text!r}: expected dotted.key=VALUE")
    try:
        value = loads_bounded(f"v = {raw}", f"override {text[:80]!r}")["v"]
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
        data = read_toml(path)
    data = apply_overrides(data, overrides)
    try:
        return msgspec.convert(data, config_type, strict=False)
    except msgspec.ValidationError as error:
        raise ConfigError(f"{where}: {error}") from error
    except (RecursionError, MemoryError) as error:
        raise ConfigError(f"{where}: cannot decode ({type(error).__name__})") from None
