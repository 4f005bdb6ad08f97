"""Argument types shared by the verbs: validated at parse time, so errors name the flag."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def endpoint(value: str) -> str:
    """argparse type for a Zenoh endpoint."""
    from shared.mesh.profiles import validate_endpoint

    try:
        return validate_endpoint(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def identifier(value: str) -> str:
    """argparse type for a fleet/UAS/sensor id."""
    from shared.ids import InvalidIdError, validate_id

    try:
        return validate_id(value)
    except InvalidIdError as error:
        raise argparse.ArgumentTypeError(str(error)) from error


def positive_int(value: str) -> int:
    """argparse type for an integer ≥ 1."""
    try:
        number = int(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(f"{value!r} is not an integer") from error
    if number < 1:
        raise argparse.ArgumentTypeError(f"{value!r} must be at least 1")
    return number


class _SetEnv(argparse.Action):
    """Store the value and export it to this process's environment, where the service runtime
    (`shared.mesh.secure.service_config_factory`) and any child process find it."""

    def __init__(self, *args: object, env: str, **kwargs: object) -> None:
        self.env = env
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]

    def __call__(self, parser, namespace, values, option_string=None) -> None:  # type: ignore[no-untyped-def]
        import os

        os.environ[self.env] = str(values)
        setattr(namespace, self.dest, values)


def pki_identity(value: str) -> str:
    """argparse type for `--identity ROLE-ID` (e.g. drone-u1, brain-b1, ground-gs)."""
    from shared.mesh.secure import parse_identity
    from shared.pki import PkiError

    try:
        parse_identity(value)
    except PkiError as error:
        raise argparse.ArgumentTypeError(str(error)) from error
    return value


def pki_dir(value: str) -> str:
    """argparse type for `--pki DIR`: an existing directory holding the fleet's `ca.pem`."""
    from pathlib import Path

    if not (Path(value) / "ca.pem").is_file():
        raise argparse.ArgumentTypeError(f"{value!r} is not a PKI directory (no ca.pem in it)")
    return value


def add_pki_arguments(parser: argparse.ArgumentParser) -> None:
    """`--pki DIR [--identity ROLE-ID]`: connect in the secure profile (docs/security.md).

    The flags set RADSWARM_PKI / RADSWARM_IDENTITY, the one place the service runtime looks;
    an onboard service (with --uas) defaults to the identity drone-{uas}.
    """
    from shared.mesh.secure import ENV_IDENTITY, ENV_PKI

    group = parser.add_argument_group("secure mesh")
    group.add_argument(
        "--pki", type=pki_dir, action=_SetEnv, env=ENV_PKI, metavar="DIR",
        help=f"PKI directory: connect over mutual TLS (also ${ENV_PKI}); --router is tls/…",
    )  # fmt: skip
    group.add_argument(
        "--identity", type=pki_identity, action=_SetEnv, env=ENV_IDENTITY, metavar="ROLE-ID",
        help=f"certificate to use, e.g. ground-gs, brain-b1 (also ${ENV_IDENTITY}; default "
        "drone-{uas} for onboard services)",
    )  # fmt: skip


def add_onboard_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags every onboard service takes: `--uas`, `--fleet`, `--router` (its drone's
    router), the secure-mesh flags and `--log-level`."""
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser.add_argument("--uas", required=True, type=identifier, metavar="ID")
    parser.add_argument("--fleet", default="default", type=identifier, metavar="F")
    parser.add_argument("--router", type=endpoint, default=DEFAULT_ROUTER, metavar="ENDPOINT")
    add_pki_arguments(parser)
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])


def seconds_up_to(max_s: float) -> Callable[[str], float]:
    """argparse type for a duration in (0, `max_s`] s."""

    def parse(value: str) -> float:
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{value!r} is not a number of seconds") from None
        if not (math.isfinite(number) and 0.0 < number <= max_s):
            raise argparse.ArgumentTypeError(f"{value!r} must be in (0, {max_s:g}] s")
        return number

    return parse


seconds = seconds_up_to(3600.0)
"""argparse type for a duration in (0, 3600] s."""


def roi(text: str) -> tuple[str, float]:
    """argparse type for `NAME:KEV` (an ROI of KEV ± 1.5 FWHM); the name is an id."""
    from shared.ids import InvalidIdError, validate_id

    name, sep, kev_text = text.rpartition(":")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"ROI {text!r} must be NAME:KEV, e.g. cs137_662:661.66")
    try:
        validate_id(name, "ROI name")
        energy_keV = float(kev_text)
    except InvalidIdError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    except ValueError:
        raise argparse.ArgumentTypeError(f"ROI {text!r}: {kev_text!r} is not keV") from None
    if not (math.isfinite(energy_keV) and 0.0 < energy_keV <= 10_000.0):
        raise argparse.ArgumentTypeError(f"ROI {text!r}: energy must be in (0, 10000] keV")
    return name, energy_keV
