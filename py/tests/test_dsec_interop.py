"""DSEC interoperability: h5py + hdf5plugin read what snowkey writes with identical values,
and `snowkey inspect --json` reports the exact figures of files written by h5py (Blosc zstd
and lz4, various integer widths, t_offset of shape () / (1,) / missing)."""
import json
import os
import pathlib
import subprocess

import h5py
import hdf5plugin
import numpy as np
import pytest

from conftest import cargo_executable, run_snowkey

MIX = np.uint64(0x9E3779B97F4A7C15)


def synth_events(n, rate=1_500_000, t_offset=52_248_000_000):
    """The formula of examples/dsec_synth.rs, in numpy."""
    i = np.arange(n, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = i * MIX
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        h = z ^ (z >> np.uint64(31))
    x = ((h >> np.uint64(20)) % np.uint64(640)).astype(np.uint16)
    y = ((h >> np.uint64(40)) % np.uint64(480)).astype(np.uint16)
    p = (h >> np.uint64(63)).astype(np.uint8)
    label = ((h >> np.uint64(10)) & np.uint64(1)).astype(np.uint8)
    t_rel = (1234 + (i.astype(object) * 1_000_000 // rate)).astype(np.int64)
    return x, y, t_rel, p, label, t_offset


def dsec_synth_bin():
    """examples/dsec_synth.rs, release build, brought up to date by cargo."""
    return cargo_executable("example", "dsec_synth")


def test_h5py_reads_what_snowkey_writes(tmp_path):
    n = 300_000
    out = tmp_path / "written_by_snowkey.h5"
    subprocess.run([str(dsec_synth_bin()), str(out), str(n), "1500000", "52248000000", "--labels"], check=True)
    x, y, t_rel, p, label, t_offset = synth_events(n)
    with h5py.File(out, "r") as f:
        ev = f["events"]
        for name, want, dtype in [("x", x, "uint16"), ("y", y, "uint16"), ("p", p, "uint8"),
                                  ("label", label, "uint8")]:
            assert ev[name].dtype == np.dtype(dtype), name
            np.testing.assert_array_equal(ev[name][:], want, err_msg=name)
        assert ev["t"].dtype == np.uint32
        np.testing.assert_array_equal(ev["t"][:].astype(np.int64), t_rel)
        assert f["t_offset"].shape == ()
        assert f["t_offset"][()] == t_offset
        assert f["t_offset"].dtype == np.int64
        ms = f["ms_to_idx"][:]
        assert ms.dtype == np.uint64
        # Issue 18: the table runs to the recording's end (last event + 1 us), so DSEC's slicer
        # serves a window up to it: ceil((t_last + 1) / 1000) + 1 entries, the tail = n.
        entries = -(-(int(t_rel[-1]) + 1) // 1000) + 1
        want_ms = np.searchsorted(t_rel, np.arange(entries) * 1000, side="left")
        assert want_ms[-1] == n
        np.testing.assert_array_equal(ms, want_ms)
        # DSEC's filter: Blosc (32001) with zstd, byte shuffle, chunked.
        for name in ["x", "y", "t", "p", "label"]:
            d = ev[name]
            assert d.chunks is not None
            plist = d.id.get_create_plist()
            ids = [plist.get_filter(k)[0] for k in range(plist.get_nfilters())]
            assert 32001 in ids, (name, ids)
            cd = plist.get_filter(ids.index(32001))[2]
            assert cd[5] == 1 and cd[6] == 5, f"shuffle on, compressor zstd: {cd}"
    # And snowkey reads its own file back with the same figures h5py computes.
    got = json.loads(run_snowkey("inspect", "--json", out).stdout)
    t_abs = t_rel + t_offset
    assert got["events"] == n
    assert got["t_first"] == int(t_abs[0]) and got["t_last"] == int(t_abs[-1])
    assert got["sum_x"] == int(x.sum(dtype=np.uint64))
    assert got["sum_y"] == int(y.sum(dtype=np.uint64))
    assert got["sum_p"] == int(p.sum(dtype=np.uint64))
    assert got["sum_t_abs"] == int(t_abs.astype(object).sum())


CASES = [
    # codec, x dtype, y dtype, t dtype, p dtype (or "pm1" for -1/1), t_offset shape
    ("zstd", "u2", "u2", "u4", "u1", ()),
    ("lz4", "u2", "u2", "u4", "u1", (1,)),
    ("zstd", "i4", "i2", "i8", "i1", (1,)),
    ("lz4", "u4", "u4", "u8", "pm1", None),
    ("zstd", "i8", "u2", "u4", "b", ()),
]


def write_python_dsec(path, codec, xd, yd, td, pd, toff_shape, n=123_457, seed=5):
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 640, n)
    y = rng.integers(0, 480, n)
    t_rel = np.sort(rng.integers(0, 2_500_000, n))
    p = rng.integers(0, 2, n)
    t_offset = 1_600_000_000_000_000 + 17  # beyond 2^32: times must be widened to i64
    comp = hdf5plugin.Blosc(cname=codec, clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE)
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        g.create_dataset("x", data=x.astype(xd), chunks=(16384,), **comp)
        g.create_dataset("y", data=y.astype(yd), chunks=(16384,), **comp)
        g.create_dataset("t", data=t_rel.astype(td), chunks=(16384,), **comp)
        stored_p = np.where(p == 1, 1, -1).astype("i1") if pd == "pm1" else p.astype(
            bool if pd == "b" else pd)
        g.create_dataset("p", data=stored_p, chunks=(16384,), **comp)
        ms = np.searchsorted(t_rel, np.arange(t_rel[-1] // 1000 + 1) * 1000, side="left")
        f.create_dataset("ms_to_idx", data=ms.astype(np.uint64), chunks=True, **comp)
        if toff_shape == ():
            f["t_offset"] = np.int64(t_offset)
        elif toff_shape == (1,):
            f["t_offset"] = np.array([t_offset], dtype=np.int64)
    if toff_shape is None:
        t_offset = 0
    return x, y, t_rel + t_offset, p, t_offset


@pytest.mark.parametrize("codec,xd,yd,td,pd,toff", CASES)
def test_snowkey_reports_exact_figures_of_python_files(tmp_path, codec, xd, yd, td, pd, toff):
    path = tmp_path / f"py_{codec}_{xd}{yd}{td}{pd}.h5"
    x, y, t_abs, p, t_offset = write_python_dsec(path, codec, xd, yd, td, pd, toff)
    got = json.loads(run_snowkey("inspect", "--json", path).stdout)
    assert got["events"] == len(x)
    assert got["t_first"] == int(t_abs[0])
    assert got["t_last"] == int(t_abs[-1])
    assert got["t_offset"] == t_offset
    assert got["sum_x"] == int(x.sum())
    assert got["sum_y"] == int(y.sum())
    assert got["sum_p"] == int(p.sum())
    assert got["on"] == int(p.sum()) and got["off"] == len(p) - int(p.sum())
    assert got["sum_t_abs"] == int(t_abs.astype(object).sum())
    assert got["duration_us"] == int(t_abs[-1] - t_abs[0])
    assert (got["width"], got["height"]) == (640, 480)
    assert (got["max_x"], got["max_y"]) == (int(x.max()), int(y.max()))


def fixtures_dir(fixtures):
    """The shared fixtures (conftest's path, else SNOWKEY_FIXTURES or /work/shared)."""
    for cand in [fixtures, os.environ.get("SNOWKEY_FIXTURES"), "/work/shared/fixtures"]:
        if cand and pathlib.Path(cand).is_dir():
            return pathlib.Path(cand)
    pytest.fail("shared fixtures not found; set SNOWKEY_FIXTURES")


def test_inspect_folder_of_fixture(fixtures):
    fixtures = fixtures_dir(fixtures)
    seq = fixtures / "dsec" / "zurich_synth_00_a"
    expected = json.loads((fixtures / "dsec" / "zurich_synth_00_a.expected.json").read_text())
    got = json.loads(run_snowkey("inspect", seq, "--json").stdout)
    for k, v in expected.items():
        assert got[k] == v, k
    for k in ["events", "t_first", "t_last", "width", "height"]:
        assert k in got


def test_unavailable_filter_is_named_with_the_fix(tmp_path):
    path = tmp_path / "zstd_plugin.h5"
    n = 5000
    t = (np.arange(n) * 7).astype(np.uint32)
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        g.create_dataset("x", data=(np.arange(n) % 640).astype(np.uint16), chunks=(1000,), **hdf5plugin.Zstd())
        g.create_dataset("y", data=(np.arange(n) % 480).astype(np.uint16))
        g.create_dataset("t", data=t)
        g.create_dataset("p", data=(np.arange(n) % 2).astype(np.uint8))
        f["ms_to_idx"] = np.searchsorted(t, np.arange(t[-1] // 1000 + 1) * 1000).astype(np.uint64)
        f["t_offset"] = np.int64(0)
    env = {k: v for k, v in os.environ.items() if k != "HDF5_PLUGIN_PATH"}
    r = run_snowkey("inspect", "--json", path, check=False, env=env)
    assert r.returncode == 1 and r.stdout == ""
    assert str(path) in r.stderr and "events/x" in r.stderr
    assert "32015" in r.stderr and "HDF5_PLUGIN_PATH" in r.stderr and "hdf5plugin" in r.stderr
    # Following the advice makes it readable.
    env["HDF5_PLUGIN_PATH"] = hdf5plugin.PLUGIN_PATH
    ok = json.loads(run_snowkey("inspect", "--json", path, env=env).stdout)
    assert ok["events"] == n and ok["sum_x"] == int((np.arange(n) % 640).sum())


def test_out_of_range_values_are_errors(tmp_path):
    path = tmp_path / "wide_x.h5"
    x, y, t_abs, p, _ = write_python_dsec(path, "zstd", "i4", "u2", "u4", "u1", ())
    with h5py.File(path, "a") as f:
        del f["events/x"]
        bad = x.astype(np.int32)
        bad[777] = 70_000
        f["events"].create_dataset("x", data=bad)
    r = run_snowkey("inspect", "--json", path, check=False)
    assert r.returncode == 1
    assert "events/x" in r.stderr and "70000" in r.stderr and "777" in r.stderr


@pytest.mark.parametrize("layout", ["contiguous", "compact"])
def test_unchunked_layouts_read_exactly(tmp_path, layout):
    """Unchunked datasets (contiguous, and compact for small files) pass the layout check
    that guards libhdf5's contiguous/compact reads against corrupt layout messages."""
    n = 1500 if layout == "compact" else 200_000  # compact data must fit in 64 KiB
    rng = np.random.default_rng(11)
    x = rng.integers(0, 640, n).astype("u2")
    y = rng.integers(0, 480, n).astype("u2")
    t = np.sort(rng.integers(0, 900_000, n)).astype("u4")
    p = rng.integers(0, 2, n).astype("u1")
    path = tmp_path / f"{layout}.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("events")
        for name, a in [("x", x), ("y", y), ("t", t), ("p", p)]:
            if layout == "compact":
                space = h5py.h5s.create_simple((n,))
                dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
                dcpl.set_layout(h5py.h5d.COMPACT)
                tid = h5py.h5t.py_create(a.dtype)
                h5py.h5d.create(g.id, name.encode(), tid, space, dcpl=dcpl).write(
                    h5py.h5s.ALL, h5py.h5s.ALL, a)
            else:
                g.create_dataset(name, data=a)
        ms = np.searchsorted(t, np.arange(int(t[-1]) // 1000 + 1) * 1000, side="left")
        f.create_dataset("ms_to_idx", data=ms.astype(np.uint64))
        f["t_offset"] = np.int64(1000)
    with h5py.File(path) as f:
        want = h5py.h5d.COMPACT if layout == "compact" else h5py.h5d.CONTIGUOUS
        assert f["events/x"].id.get_create_plist().get_layout() == want
    got = json.loads(run_snowkey("inspect", "--json", path).stdout)
    assert got["events"] == n
    assert got["sum_x"] == int(x.sum()) and got["sum_y"] == int(y.sum())
    assert got["t_first"] == int(t[0]) + 1000 and got["t_last"] == int(t[-1]) + 1000
