"""Shared helpers for the Python interoperability tests."""
import functools
import json
import os
import pathlib
import re
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = pathlib.Path(os.environ.get("SNOWKEY_FIXTURES") or (REPO / ".." / "shared" / "fixtures")).resolve()
# The recipe of the Rust `generate` tests (tests/it/pipeline_common), shared with them.
FIXTURE_RECIPE = (REPO / "tests" / "data" / "fixture_recipe.toml").read_text()


def fixture_seq() -> pathlib.Path:
    """The shared DSEC fixture sequence dsec/zurich_synth_00_a."""
    for root in [FIXTURES, os.environ.get("SNOWKEY_FIXTURES"), "/work/shared/fixtures"]:
        if root and (pathlib.Path(root) / "dsec" / "zurich_synth_00_a").is_dir():
            return pathlib.Path(root) / "dsec" / "zurich_synth_00_a"
    pytest.fail("DSEC fixture dsec/zurich_synth_00_a not found; set SNOWKEY_FIXTURES")


def fixture_recipe(name, seed, train, test, duration_ms, extra=""):
    """FIXTURE_RECIPE (backgrounds `seqs/zurich_synth_00_{a,b}`, simulated snow, disparity
    depth) with its name, seed, `(sequences, frames_per_sequence)` per split and snow clip
    length replaced, without its [augment] table, and `extra` tables appended."""
    t = FIXTURE_RECIPE
    t = re.sub(r'^name = .*$', f'name = "{name}"', t, count=1, flags=re.M)
    t = re.sub(r'^seed = .*$', f"seed = {seed}", t, count=1, flags=re.M)
    for split, (n, f) in [("train", train), ("test", test)]:
        t, k = re.subn(rf"\[splits\.{split}\]\nsequences = \d+\nframes_per_sequence = \d+\n",
                       f"[splits.{split}]\nsequences = {n}\nframes_per_sequence = {f}\n", t)
        assert k == 1, split
    t, k = re.subn(r"^duration_ms = \d+$", f"duration_ms = {duration_ms}", t, flags=re.M)
    t, a = re.subn(r"\[augment\]\n(?:[^\[].*\n)*", "", t)
    assert k == 1 and a == 1, "tests/data/fixture_recipe.toml changed shape"
    return t + extra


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
