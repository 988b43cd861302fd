"""`snowkey simulate snow` read back by h5py: DSEC layout, determinism, snow statistics."""
import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter)
import numpy as np

from conftest import run_snowkey

ARGS = ["--width", "320", "--height", "240", "--duration-ms", "80", "--density", "30"]


def simulate(tmp_path, name, *extra):
    out = tmp_path / name
    r = run_snowkey("simulate", "snow", "--out", out, *ARGS, *extra)
    assert "events" in r.stderr
    with h5py.File(out, "r") as f:
        ev = {k: f["events"][k][()] for k in "xytp"}
        return ev, f["ms_to_idx"][()], f["t_offset"][()], {k: f["events"][k].dtype for k in "xytp"}


def test_dsec_layout_and_ranges(tmp_path):
    ev, ms_to_idx, t_offset, dtypes = simulate(tmp_path, "a.h5", "--seed", "4")
    assert dtypes == {"x": np.uint16, "y": np.uint16, "t": np.uint32, "p": np.uint8}
    assert t_offset == 0
    t = ev["t"].astype(np.int64) + t_offset
    assert len(t) > 10_000
    assert np.all(np.diff(t) >= 0)
    assert ev["x"].max() < 320 and ev["y"].max() < 240
    assert set(np.unique(ev["p"])) == {0, 1}
    assert 0 < t[0] and t[-1] <= 80_000
    # ms_to_idx[ms] = first index with t >= ms * 1000
    ms = np.arange(len(ms_to_idx))
    assert np.array_equal(ms_to_idx, np.searchsorted(ev["t"], ms * 1000, side="left"))


def test_seeded(tmp_path):
    a = simulate(tmp_path, "a.h5", "--seed", "1")[0]
    b = simulate(tmp_path, "b.h5", "--seed", "1")[0]
    c = simulate(tmp_path, "c.h5", "--seed", "2")[0]
    assert all(np.array_equal(a[k], b[k]) for k in "xytp")
    assert not all(len(a[k]) == len(c[k]) and np.array_equal(a[k], c[k]) for k in "xytp")


def test_on_leads_off_trails_in_the_fall_direction(tmp_path):
    # No wind or noise: flakes fall straight down, so in a short window the ON events of
    # the recording lie below (larger y) the OFF events of the same columns.
    ev, *_ = simulate(tmp_path, "d.h5", "--seed", "9", "--wind", "0", "--gust", "0",
                      "--flutter", "0", "--background-rate-hz", "0", "--hot-pixels", "0")
    t = ev["t"].astype(np.int64)
    below = total = 0
    for t0 in range(20_000, 78_000, 2_000):
        m = (t >= t0) & (t < t0 + 2_000)
        x, y, p = ev["x"][m].astype(int), ev["y"][m].astype(int), ev["p"][m]
        for col in np.unique(x):
            on, off = y[(x == col) & (p == 1)], y[(x == col) & (p == 0)]
            if len(on) and len(off):
                total += 1
                below += on.mean() > off.mean()
    assert total > 200
    assert below / total > 0.8, (below, total)


def test_bad_flag_is_named(tmp_path):
    r = run_snowkey("simulate", "snow", "--out", tmp_path / "x.h5", "--density", "-3", check=False)
    assert r.returncode != 0
    assert "--density" in r.stderr
    assert not (tmp_path / "x.h5").exists()
