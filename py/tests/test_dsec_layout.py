"""Read a `snowkey generate` dataset in the DSEC-like layout the way DSEC's own tools do.

uzh-rpg/DSEC's loader opens `events/left/events.h5` with h5py + hdf5plugin and slices a
time window through `ms_to_idx` (its EventSlicer: subtract t_offset, look up
ms_to_idx[floor(t0/1000)] and ms_to_idx[ceil(t1/1000)], refine to t0 <= t < t1). Here the
windows are fixed 80 ms windows 50 ms apart, so they overlap: the sequence holds each
sample's window with the earlier window winning (docs/dataset.md), which is checked against
the per-sample parts.
"""
import json
import math
import os
import pathlib

import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter)
import numpy as np
import pytest
from PIL import Image

import conftest

RECIPE = """version = 1
name = "dsec-layout"
seed = 11
[splits.train]
sequences = 1
frames_per_sequence = 3
[splits.test]
sequences = 1
frames_per_sequence = 2
[background]
source = "dsec"
root = "seqs"
[background.sequences]
train = ["zurich_synth_00_a"]
test = ["zurich_synth_00_b"]
[snow]
source = "simulated"
[snow.simulator]
clips = { train = 1, test = 1 }
width = 320
height = 240
duration_ms = 400
flakes = 40.0
[sampling]
window = "fixed"
window_ms = 80.0
[depth]
source = "dsec-disparity"
[output]
layout = "dsec"
"""


def fixture_seq():
    for root in [conftest.FIXTURES, os.environ.get("SNOWKEY_FIXTURES"), "/work/shared/fixtures"]:
        if root and (pathlib.Path(root) / "dsec" / "zurich_synth_00_a").is_dir():
            return pathlib.Path(root) / "dsec" / "zurich_synth_00_a"
    pytest.fail("DSEC fixture dsec/zurich_synth_00_a not found; set SNOWKEY_FIXTURES")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("dsec_layout")
    (d / "seqs").mkdir()
    for n in ["zurich_synth_00_a", "zurich_synth_00_b"]:
        (d / "seqs" / n).symlink_to(fixture_seq())
    (d / "r.toml").write_text(RECIPE)
    conftest.run_snowkey("generate", d / "r.toml", "--out", d / "out", "--no-stats", cwd=d)
    return d / "out"


def slice_like_dsec(f, t0, t1):
    """DSEC's EventSlicer.get_events (absolute µs in, absolute µs out)."""
    t_offset = int(f["t_offset"][()])
    ms_to_idx = np.asarray(f["ms_to_idx"], dtype=np.int64)
    a_ms, b_ms = (t0 - t_offset) // 1000, math.ceil((t1 - t_offset) / 1000)
    a = ms_to_idx[min(max(a_ms, 0), len(ms_to_idx) - 1)] if a_ms < len(ms_to_idx) else f["events/t"].shape[0]
    b = ms_to_idx[b_ms] if b_ms < len(ms_to_idx) else f["events/t"].shape[0]
    t = f["events/t"][a:b].astype(np.int64) + t_offset
    keep = (t >= t0) & (t < t1)
    return {k: f[f"events/{k}"][a:b][keep] for k in ["x", "y", "p", "label"]} | {"t": t[keep]}


def sequences(root):
    return sorted(p for split in ["train", "test"] for p in (root / split).iterdir())


def test_events_h5_is_dsec_and_ms_to_idx_is_searchsorted_left(dataset):
    for seq in sequences(dataset):
        with h5py.File(seq / "events/left/events.h5", "r") as f:
            dt = {k: f[f"events/{k}"].dtype for k in ["x", "y", "t", "p", "label"]}
            assert dt == {"x": np.uint16, "y": np.uint16, "t": np.uint32, "p": np.uint8, "label": np.uint8}
            for k in ["x", "y", "t", "p", "label"]:
                fid, _, cd, name = f[f"events/{k}"].id.get_create_plist().get_filter(0)
                assert (fid, name) == (32001, b"blosc") and cd[6] == 5, "Blosc with zstd (code 5)"
            assert f["ms_to_idx"].dtype == np.uint64 and f["t_offset"].dtype == np.int64
            t = f["events/t"][:].astype(np.int64)
            assert t.size > 1000 and np.all(np.diff(t) >= 0)
            ms = np.asarray(f["ms_to_idx"])
            assert len(ms) == t[-1] // 1000 + 1 and ms[0] == 0
            np.testing.assert_array_equal(ms, np.searchsorted(t, np.arange(len(ms)) * 1000, side="left"))
            assert set(np.unique(f["events/label"][:])) <= {0, 1}


def test_windows_sliced_through_ms_to_idx_match_the_sample_parts(dataset):
    overlapped = 0
    for seq in sequences(dataset):
        metas = sorted((json.loads(p.read_text()) for p in (seq / "meta").glob("*.json")),
                       key=lambda m: m["window"]["t0"])
        end = None
        with h5py.File(seq / "events/left/events.h5", "r") as f:
            assert int(f["t_offset"][()]) == metas[0]["window"]["t0"]
            for m in metas:
                w0, w1 = m["window"]["t0"], m["window"]["t1"]
                c0 = w0 if end is None else max(w0, end)
                end = w1 if end is None else max(end, w1)
                overlapped += c0 > w0
                got = slice_like_dsec(f, c0, w1)
                with h5py.File(seq / "events/left/samples" / f"{m['name']}.h5", "r") as part:
                    pt = part["t"][:]
                    keep = (pt >= c0) & (pt < w1)
                    np.testing.assert_array_equal(got["t"], pt[keep])
                    for k in ["x", "y", "p", "label"]:
                        np.testing.assert_array_equal(got[k], part[k][:][keep])
                # The sample's own window in the part is complete: meta counts match.
                with h5py.File(seq / "events/left/samples" / f"{m['name']}.h5", "r") as part:
                    c = m["counts"]
                    assert part["t"].shape[0] == c["background_kept"] + c["snow_kept"]
    assert overlapped > 0, "fixed 80 ms windows 50 ms apart must overlap"


def test_images_timestamps_exposures_and_identity_maps(dataset):
    for seq in sequences(dataset):
        names = sorted(p.stem for p in (seq / "images/left/snowy").glob("*.png"))
        assert names == sorted(p.stem for p in (seq / "images/left/gt").glob("*.png"))
        assert names == sorted(p.stem for p in (seq / "images/left/mask").glob("*.png"))
        for n in names:
            assert Image.open(seq / "images/left/snowy" / f"{n}.png").size == (640, 480)
        ts = [int(l) for l in (seq / "images/timestamps.txt").read_text().split()]
        rows = [l for l in (seq / "images/left/exposure_timestamps.txt").read_text().splitlines()
                if not l.startswith("#")]
        assert len(ts) == len(rows) == len(names)
        for n, t, row in zip(names, ts, rows):
            m = json.loads((seq / "meta" / f"{n}.json").read_text())
            s, e = (int(v) for v in row.split(","))
            assert (s, e) == (m["exposure"]["t0"], m["exposure"]["t1"]) and s <= t <= e
            assert t == m["frame"]["t"]
        with h5py.File(seq / "events/left/rectify_map.h5", "r") as f:
            rm = f["rectify_map"][:]
        assert rm.shape == (480, 640, 2)
        yy, xx = np.mgrid[0:480, 0:640]
        np.testing.assert_array_equal(rm[..., 0], xx)
        np.testing.assert_array_equal(rm[..., 1], yy)
        cal = (seq / "calibration/cam_to_cam.yaml").read_text()
        ks = [l.split(":", 1)[1].strip() for l in cal.splitlines() if "camera_matrix" in l]
        assert len(ks) == 4 and len(set(ks)) == 1, "raw and rectified cameras must agree"
