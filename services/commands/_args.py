"""Argument types shared by the verbs: validated at parse time, so errors name the flag."""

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
