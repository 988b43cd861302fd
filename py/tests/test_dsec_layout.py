"""Read a `snowkey generate` dataset in the DSEC-like layout the way DSEC's own tools do.

uzh-rpg/DSEC's loader opens `events/left/events.h5` with h5py + hdf5plugin and slices a
time window through `ms_to_idx` with its EventSlicer (scripts/utils/eventslicer.py),
reimplemented below from its published behaviour: subtract t_offset, look up
ms_to_idx[floor(t0/1000)] and ms_to_idx[ceil(t1/1000)], **None when either millisecond is
not an entry**, refine to t0 <= t < t1. Two datasets: the default windows (disjoint), where
every sample window sliced from the sequence equals the sample's own file, and fixed 80 ms
windows 50 ms apart, which overlap: there the sequence holds each sample's window with the
earlier window winning (docs/dataset.md), checked against the per-sample parts.
"""
import json
import math

import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter)
import numpy as np
import pytest
from PIL import Image

import conftest

RECIPE = conftest.fixture_recipe(
    "dsec-layout", 11, (1, 3), (1, 2), 400,
    extra='[sampling]\nwindow = "fixed"\nwindow_ms = 80.0\n[output]\nlayout = "dsec"\n',
)


# The same recipe with the default sampling windows (`[t0, t0 + max(exposure, 10 ms))`).
DEFAULT_WINDOWS = RECIPE.replace('[sampling]\nwindow = "fixed"\nwindow_ms = 80.0\n', "")
assert DEFAULT_WINDOWS != RECIPE


def generate(tmp_path_factory, recipe):
    d = tmp_path_factory.mktemp("dsec_layout")
    (d / "seqs").mkdir()
    for n in ["zurich_synth_00_a", "zurich_synth_00_b"]:
        (d / "seqs" / n).symlink_to(conftest.fixture_seq())
    (d / "r.toml").write_text(recipe)
    conftest.run_snowkey("generate", d / "r.toml", "--out", d / "out", "--no-stats", cwd=d)
    return d / "out"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return generate(tmp_path_factory, RECIPE)


@pytest.fixture(scope="module")
def disjoint(tmp_path_factory):
    return generate(tmp_path_factory, DEFAULT_WINDOWS)


class EventSlicer:
    """DSEC's EventSlicer (scripts/utils/eventslicer.py) as published: the same look-ups,
    refusals and refinement, in plain numpy. One deviation, which numpy >= 2 forces: `t` is
    cast to int64 before `t_offset` is added (the published `uint32 array + t_offset` raises
    OverflowError under numpy 2 for DSEC's GPS-time offsets; docs/dataset.md)."""

    def __init__(self, h5f):
        self.h5f = h5f
        self.events = {k: h5f[f"events/{k}"] for k in ["p", "x", "y", "t"]}
        self.ms_to_idx = np.asarray(h5f["ms_to_idx"], dtype="int64")
        self.t_offset = int(h5f["t_offset"][()]) if "t_offset" in list(h5f.keys()) else 0
        self.t_final = int(self.events["t"][-1]) + self.t_offset

    def get_events(self, t_start_us, t_end_us):
        assert t_start_us < t_end_us
        t_start_us -= self.t_offset
        t_end_us -= self.t_offset
        t_start_ms, t_end_ms = math.floor(t_start_us / 1000), math.ceil(t_end_us / 1000)
        t_start_ms_idx, t_end_ms_idx = self.ms2idx(t_start_ms), self.ms2idx(t_end_ms)
        if t_start_ms_idx is None or t_end_ms_idx is None:
            return None  # "Cannot guarantee window size anymore"
        time_array = np.asarray(self.events["t"][t_start_ms_idx:t_end_ms_idx])
        a, b = self.get_time_indices_offsets(time_array, t_start_us, t_end_us)
        events = {"t": time_array[a:b].astype(np.int64) + self.t_offset}
        for k in ["p", "x", "y"]:
            events[k] = np.asarray(self.events[k][t_start_ms_idx + a:t_start_ms_idx + b])
            assert events[k].size == events["t"].size
        return events

    @staticmethod
    def get_time_indices_offsets(time_array, time_start_us, time_end_us):
        assert time_array.ndim == 1
        if time_array[-1] < time_start_us:
            return time_array.size, time_array.size
        idx_start = next(i for i in range(time_array.size) if time_array[i] >= time_start_us)
        idx_end = time_array.size
        for i in range(time_array.size - 1, -1, -1):
            if time_array[i] >= time_end_us:
                idx_end = i
            else:
                break
        return idx_start, idx_end

    def ms2idx(self, time_ms):
        assert time_ms >= 0
        if time_ms >= self.ms_to_idx.size:
            return None
        return self.ms_to_idx[time_ms]


def slice_like_dsec(f, t0, t1):
    """EventSlicer.get_events over [t0, t1) (absolute µs), with the labels of the same
    index range; fails when the slicer refuses the window."""
    s = EventSlicer(f)
    ev = s.get_events(t0, t1)
    assert ev is not None, f"DSEC's slicer refuses [{t0}, {t1}) (ms_to_idx has {s.ms_to_idx.size} entries)"
    r0 = int(np.searchsorted(f["events/t"][:].astype(np.int64) + s.t_offset, t0, side="left"))
    ev["label"] = f["events/label"][r0:r0 + ev["t"].size]
    return ev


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
            # One entry per millisecond up to the latest sample window's end (ceil), so
            # DSEC's slicer serves every window; the entries past the last event are N.
            metas = [json.loads(p.read_text()) for p in (seq / "meta").glob("*.json")]
            t1_last = max(m["window"]["t1"] for m in metas) - int(f["t_offset"][()])
            assert t1_last > t[-1]
            assert len(ms) == math.ceil(t1_last / 1000) + 1 and ms[0] == 0
            assert ms[-1] == t.size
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


def test_dsec_slicer_serves_every_sample_window_equal_to_the_sample_file(disjoint):
    samples = 0
    for seq in sequences(disjoint):
        metas = sorted((json.loads(p.read_text()) for p in (seq / "meta").glob("*.json")),
                       key=lambda m: m["window"]["t0"])
        assert all(a["window"]["t1"] <= b["window"]["t0"] for a, b in zip(metas, metas[1:])), \
            "default windows should not overlap"
        with h5py.File(seq / "events/left/events.h5", "r") as f:
            slicer = EventSlicer(f)
            for m in metas:
                w0, w1 = m["window"]["t0"], m["window"]["t1"]
                got = slicer.get_events(w0, w1)
                assert got is not None, f"{seq.name}/{m['name']}: DSEC's slicer refuses [{w0}, {w1})"
                with h5py.File(seq / "events/left/samples" / f"{m['name']}.h5", "r") as part:
                    assert part["t"].shape[0] > 0
                    for k in "txyp":
                        np.testing.assert_array_equal(got[k], part[k][:], err_msg=f"{m['name']}: {k}")
                samples += 1
            # Past the recording's end the slicer refuses, as published.
            assert slicer.get_events(w1 + 1000 * slicer.ms_to_idx.size, w1 + 1000 * slicer.ms_to_idx.size + 1) is None
    assert samples == 5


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
