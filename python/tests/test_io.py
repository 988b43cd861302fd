"""read_events / iter_events / write_events / DsecSequence against h5py and the CLI."""
import errno

import h5py
import numpy as np
import pytest

import snowkey
from conftest import run_snowkey


def test_read_dsec_whole_and_window_through_ms_to_idx(dsec_seq):
    path = dsec_seq / "events" / "left" / "events.h5"
    ev, size = snowkey.read_events(path)
    with h5py.File(path, "r") as f:
        x, y, t, p = (f["events"][k][()] for k in "xytp")
        off = int(f["t_offset"][()])
    assert size == (640, 480)
    assert ev.dtype == snowkey.EVENT_DTYPE and len(ev) == len(t)
    np.testing.assert_array_equal(ev["x"], x)
    np.testing.assert_array_equal(ev["y"], y)
    np.testing.assert_array_equal(ev["t"], t.astype(np.int64) + off)
    np.testing.assert_array_equal(ev["p"], p)
    t0 = int(ev["t"][0]) + 12_345
    t1 = t0 + 50_000
    w, _ = snowkey.read_events(path, t0, t1)
    sel = (ev["t"] >= t0) & (ev["t"] < t1)
    assert len(w) == sel.sum() > 0
    np.testing.assert_array_equal(w, ev[sel])


def test_iter_events_concatenates_to_the_file(dsec_seq):
    path = dsec_seq / "events" / "left" / "events.h5"
    ev, _ = snowkey.read_events(path)
    parts = list(snowkey.iter_events(path, window_us=20_000))
    assert len(parts) > 2
    t0s = [t for t, _ in parts]
    assert t0s == [t0s[0] + 20_000 * k for k in range(len(parts))]
    for t, e in parts:
        assert len(e) == 0 or (e["t"].min() >= t and e["t"].max() < t + 20_000)
    np.testing.assert_array_equal(np.concatenate([e for _, e in parts]), ev)


@pytest.mark.parametrize("layout,ext", [("dsec", "h5"), ("evsnow", "h5"), ("npy", "npy"), ("evt3", "raw"), ("csv", "csv")])
def test_write_read_round_trip(tmp_path, dsec_seq, layout, ext):
    ev, _ = snowkey.read_events(dsec_seq / "events" / "left" / "events.h5")
    ev = ev[:5000]
    out = tmp_path / f"e.{ext}"
    snowkey.write_events(out, ev, width=640, height=480, layout=layout)
    back, _ = snowkey.read_events(out)
    np.testing.assert_array_equal(back[["x", "y", "t", "p"]], ev[["x", "y", "t", "p"]])
    # The CLI reads what the package wrote.
    r = run_snowkey("inspect", out)
    assert "5000" in r.stdout.replace(",", "").replace("_", ""), r.stdout


def test_labels_are_written_and_read(tmp_path):
    ev = np.zeros(4, dtype=snowkey.LABELLED_EVENT_DTYPE)
    ev["x"], ev["y"], ev["t"], ev["p"], ev["label"] = [1, 2, 3, 4], [0, 1, 0, 1], [10, 20, 30, 40], [0, 1, 1, 0], [0, 1, 0, 1]
    for layout in ["dsec", "evsnow"]:
        out = tmp_path / f"{layout}.h5"
        snowkey.write_events(out, ev, width=8, height=4, layout=layout)
        back, _ = snowkey.read_events(out)
        assert back.dtype == snowkey.LABELLED_EVENT_DTYPE
        np.testing.assert_array_equal(back, ev)


def test_packed_user_arrays_are_accepted(tmp_path):
    dt = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])  # packed, another order
    ev = np.zeros(3, dtype=dt)
    ev["t"], ev["x"], ev["y"], ev["p"] = [5, 6, 7], [1, 2, 3], [1, 1, 1], [1, 0, 1]
    out = tmp_path / "e.npy"
    snowkey.write_events(out, ev, width=4, height=4, layout="npy")
    back, _ = snowkey.read_events(out)
    np.testing.assert_array_equal(back["t"], ev["t"])
    np.testing.assert_array_equal(back["x"], ev["x"])


def test_dsec_sequence(dsec_seq):
    s = snowkey.DsecSequence(dsec_seq)
    assert len(s) == len(s.timestamps) > 0
    assert s.exposures.shape == (len(s), 2) and (s.exposures[:, 1] > s.exposures[:, 0]).all()
    f = s.frame(0)
    from PIL import Image
    want = np.asarray(Image.open(dsec_seq / "images" / "left" / "rectified" / "000000.png").convert("RGB"))
    np.testing.assert_array_equal(f, want)
    assert s.frame(0, event_view=True).shape == (480, 640, 3)
    m = s.rectify_map
    with h5py.File(dsec_seq / "events" / "left" / "rectify_map.h5", "r") as h:
        np.testing.assert_array_equal(m, h["rectify_map"][()])
    assert "intrinsics" in s.calibration
    t = int(s.exposures[0, 0])
    ev = s.events(t, t + 10_000)
    assert len(ev) > 0 and ev["t"].min() >= t and ev["t"].max() < t + 10_000


def test_missing_file_is_file_not_found_with_the_cli_message(tmp_path):
    p = tmp_path / "missing.h5"
    with pytest.raises(FileNotFoundError) as e:
        snowkey.read_events(p)
    assert e.value.errno == errno.ENOENT and e.value.filename == str(p)
    cli = run_snowkey("inspect", p, check=False)
    assert cli.returncode != 0
    assert str(p) in str(e.value) and "No such file or directory" in str(e.value)


def test_corrupt_file_is_oserror_and_bad_arguments_are_valueerror(tmp_path):
    p = tmp_path / "junk.raw"
    p.write_bytes(b"% evt 3.0\n% format EVT3;height=480;width=640\n% end\n" + b"\xff" * 7)
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)
    with pytest.raises(OSError) as e:
        snowkey.read_events(bad)
    assert str(bad) in str(e.value)
    with pytest.raises(ValueError, match="width and height"):
        snowkey.read_events(p, width=10)
    with pytest.raises(ValueError, match="window_us"):
        snowkey.iter_events(p, window_us=0)
