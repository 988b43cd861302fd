"""Shared helpers for the Python interoperability tests."""
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = pathlib.Path(os.environ.get("SNOWKEY_FIXTURES") or (REPO / ".." / "shared" / "fixtures")).resolve()


def snowkey_bin() -> str:
    return os.environ.get("SNOWKEY_BIN", str(REPO / "target" / "debug" / "snowkey"))


def run_snowkey(*args, check=True, **kw):
    """Run the snowkey binary, returning the CompletedProcess (text mode)."""
    return subprocess.run([snowkey_bin(), *map(str, args)], capture_output=True, text=True, check=check, **kw)


@pytest.fixture
def fixtures() -> pathlib.Path:
    return FIXTURES
