"""Shared helpers for the Python interoperability tests."""
import functools
import json
import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = pathlib.Path(os.environ.get("SNOWKEY_FIXTURES") or (REPO / ".." / "shared" / "fixtures")).resolve()


@functools.lru_cache(maxsize=None)
def cargo_executable(kind: str, name: str) -> str:
    """The release build of a binary (`kind` "bin") or example ("example"), brought up to
    date by cargo (a no-op after `make`), at the path cargo reports: never a stale or
    debug binary left in target/."""
    out = subprocess.run(
        ["cargo", "build", "--release", f"--{kind}", name, "--message-format=json-render-diagnostics"],
        cwd=REPO, check=True, stdout=subprocess.PIPE, text=True,
    ).stdout
    for line in out.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == name and msg.get("executable"):
            return msg["executable"]
    raise RuntimeError(f"cargo built no executable for {kind} {name}")


def snowkey_bin() -> str:
    """`SNOWKEY_BIN` (set by `make test` to the binary it just built), else the release
    binary, built first if out of date."""
    return os.environ.get("SNOWKEY_BIN") or cargo_executable("bin", "snowkey")


def run_snowkey(*args, check=True, **kw):
    """Run the snowkey binary, returning the CompletedProcess (text mode)."""
    return subprocess.run([snowkey_bin(), *map(str, args)], capture_output=True, text=True, check=check, **kw)


@pytest.fixture
def fixtures() -> pathlib.Path:
    return FIXTURES
