"""Fixtures for the whole suite."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from shared.mesh.secure import ENV_IDENTITY, ENV_PKI


@pytest.fixture(autouse=True)
def _no_inherited_pki() -> Iterator[None]:
    """Each test starts in the plain profile and leaves no PKI selection behind.

    `--pki`/`--identity` set RADSWARM_PKI/RADSWARM_IDENTITY in the process environment so that a
    verb's child processes inherit them; a test that parses those flags in-process would
    otherwise switch every later test's services to TLS.
    """
    saved = {name: os.environ.pop(name, None) for name in (ENV_PKI, ENV_IDENTITY)}
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@pytest.fixture
def short_dir() -> Iterator[Path]:
    """A fresh directory under /tmp with a short path (AF_UNIX paths are ≤ 107 bytes)."""
    with tempfile.TemporaryDirectory(prefix="czt-") as d:
        yield Path(d)
