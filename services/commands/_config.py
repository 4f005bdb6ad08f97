"""Flags or a node's TOML table into a service's config, with errors that say where.

The one entry-point pattern: a command parses its flags with argparse (types only turn text
into values), `config_from_flags` validates them into the service's msgspec config, and the
command runs the service with it. `radswarm service` does the same from the node's TOML
(`config_from_node`): the table's values and its `args` (more flags of the verb, parsed by the
verb's own argparse definitions) go into the same config. A bad value is reported as
`argument --flag: reason` (exit 2, like any argparse error) or `FILE: table.key: reason`.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:  # msgspec and the configs are imported when a service runs, not for --help
    import msgspec

C = TypeVar("C", bound="msgspec.Struct")

AddArguments = Callable[[argparse.ArgumentParser], None]


def given_flags(config_type: type[msgspec.Struct], args: argparse.Namespace) -> dict[str, Any]:
    """The parsed values of `config_type`'s fields that were given (None: use the default)."""
    values = vars(args)
    return {
        name: values[name] for name in config_type.__struct_fields__ if values.get(name) is not None
    }


def flag_of(parser: argparse.ArgumentParser, field: str | None) -> str | None:
    """The option string of the flag that sets `field` (its argparse dest)."""
    for action in parser._actions:
        if action.dest == field and action.option_strings:
            return max(action.option_strings, key=len)
    return None


def config_from_flags(
    parser: argparse.ArgumentParser, config_type: type[C], args: argparse.Namespace
) -> C:
    """Validate the parsed flags into `config_type`; a bad value exits 2 naming its flag."""
    from shared.service_config import decode_config, error_field

    try:
        return decode_config(config_type, given_flags(config_type, args))
    except ValueError as error:  # msgspec.ValidationError is a ValueError
        field, reason = error_field(error)
        flag = flag_of(parser, field)
        parser.error(f"argument {flag}: {reason}" if flag else reason)


class FlagError(ValueError):
    """A flag from a file that argparse refuses (unknown, or not a value of its type)."""


class _RaisingParser(argparse.ArgumentParser):
    """An argparse parser whose errors are exceptions (the flags come from a file)."""

    def error(self, message: str) -> Any:  # type: ignore[override]
        raise FlagError(message)


def parse_extra_flags(add_arguments: AddArguments, argv: Sequence[str]) -> dict[str, Any]:
    """The values of the flags in `argv` alone (no defaults, none required)."""
    parser = _RaisingParser(add_help=False)
    add_arguments(parser)
    for action in parser._actions:
        action.default = argparse.SUPPRESS
        action.required = False
    return vars(parser.parse_args(list(argv)))


def config_from_node(
    config_type: type[C],
    fields: Mapping[str, Any],
    toml_keys: Mapping[str, str],
    table: str,
    extra_args: Sequence[str],
    add_arguments: AddArguments,
    where: str,
) -> C:
    """Validate a node table's values, then its `args` flags over them, into `config_type`.

    `toml_keys` maps a config field to the TOML key it was read from, for the error message;
    raises `ConfigError` naming the file and the key, or the flag in `[table] args`.
    """
    from shared.config import ConfigError
    from shared.service_config import decode_config, error_field

    try:
        extra = parse_extra_flags(add_arguments, extra_args)
    except FlagError as error:
        raise ConfigError(f"{where}: [{table}] args: {error}") from error
    extra = {k: v for k, v in extra.items() if k in config_type.__struct_fields__}
    try:
        return decode_config(config_type, {**fields, **extra})
    except ValueError as error:  # msgspec.ValidationError is a ValueError
        field, reason = error_field(error)
        if field is not None and field in extra:
            parser = _RaisingParser(add_help=False)
            add_arguments(parser)
            raise ConfigError(
                f"{where}: [{table}] args: argument {flag_of(parser, field)}: {reason}"
            ) from error
        key = toml_keys.get(field or "", field)
        raise ConfigError(f"{where}: {key}: {reason}" if key else f"{where}: {reason}") from error


@dataclass(frozen=True)
class Entry:
    """How a command runs its service: its flags, its config type (imported when needed, so
    `--help` stays fast) and the service's `run(config) -> exit code`."""

    add_arguments: AddArguments
    config_type: Callable[[], type[msgspec.Struct]]
    run: Callable[[Any], int]

    def handler(self, parser: argparse.ArgumentParser) -> Callable[[argparse.Namespace], int]:
        """The argparse handler: flags → validated config → the service."""

        def handle(args: argparse.Namespace) -> int:
            return self.run(config_from_flags(parser, self.config_type(), args))

        return handle
