"""Argument types and flag groups the commands share. The types turn text into values; a
service's values are then validated by its config (`shared.service_config`), once."""

from __future__ import annotations

import argparse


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


def check_pki_dir(value: str) -> str:
    """`value` if it is an existing directory holding the fleet's `ca.pem`, else ValueError."""
    from pathlib import Path

    if not (Path(value) / "ca.pem").is_file():
        raise ValueError(f"{value!r} is not a PKI directory (no ca.pem in it)")
    return value


def pki_dir(value: str) -> str:
    """argparse type for `--pki DIR`: an existing directory holding the fleet's `ca.pem`."""
    try:
        return check_pki_dir(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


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
    router), the secure-mesh flags and `--log-level`. Values are checked by the service's
    config (`shared.service_config.OnboardConfig`), which also holds the defaults."""
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser.add_argument("--uas", required=True, metavar="ID")
    parser.add_argument("--fleet", metavar="F", help="default: default")
    parser.add_argument("--router", metavar="ENDPOINT", help=f"default: {DEFAULT_ROUTER}")
    add_pki_arguments(parser)
    add_log_level_argument(parser)


def add_log_level_argument(parser: argparse.ArgumentParser) -> None:
    """`--log-level {debug,info,warning}` (default info; checked by the service's config)."""
    parser.add_argument("--log-level", metavar="{debug,info,warning}", help="default: info")


def integer(text: str) -> int:
    """argparse type for an integer, decimal or with a 0x/0o/0b prefix."""
    try:
        return int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def roi(text: str) -> tuple[str, float]:
    """argparse type for `NAME:KEV` (an ROI of KEV ± 1.5 FWHM), split into its name and
    energy; the service's config checks both."""
    name, sep, kev_text = text.rpartition(":")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"ROI {text!r} must be NAME:KEV, e.g. cs137_662:661.66")
    try:
        return name, float(kev_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"ROI {text!r}: {kev_text!r} is not keV") from None


def geodetic(text: str) -> tuple[float, float, float]:
    """argparse type for `LAT,LON,ALT` (degrees, degrees, ellipsoidal metres), split into
    numbers; the service's config checks their ranges."""
    try:
        lat, lon, alt = (float(p) for p in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected LAT,LON,ALT, e.g. 47.3977,8.5456,488.0"
        ) from None
    return lat, lon, alt
