"""snowkey's event writers checked by outside readers, not by snowkey's own decoders.

- RAW EVT 3.0, RAW EVT 2.0 and DAT: expelliarmus (`Wizard(encoding=...)`, a C decoder
  independent of openeb and of snowkey), plus the DAT layout decoded by hand.
- EVT 3.0 times: decoders disagree on the low part right after a TIME_HIGH (openeb resets
  it to 0, ROS' event_camera_codecs and expelliarmus keep it; docs/formats.md), so the
  writer follows every TIME_HIGH with a TIME_LOW. The times are checked with two small
  reference decoders written here, one per rule, which must both give the written times.
  expelliarmus' own EVT 3.0 times are compared only on a stream whose low part never goes
  back: its `src/evt3.c` (1.1.x) adds a 4096 us "low overflow" whenever a TIME_LOW is
  smaller than the previous one, even when a TIME_HIGH already advanced the high part, so
  on other streams its times drift by 4096 us per such step (modelled below and checked,
  so a change in expelliarmus shows up here). Its x, y, p and order are compared always.
- NPY / NPZ: numpy.load; CSV: Python's csv module.

The streams hold events at exact multiples of 4096 us right after events with a non-zero
low part (the case the two EVT 3.0 rules read 4095 us apart), at and around the 2^24 us
TIME_HIGH rollover, VECT_12 runs, and a gap longer than the 8.4 s TIME_HIGH step.
"""
import csv
import pathlib

import numpy as np
from expelliarmus import Wizard

from conftest import run_snowkey

W, H = 640, 480
ROLL = 1 << 24


def crafted_events():
    """A sorted stream (t, x, y, p) with the hard cases of the EVT formats."""
    rng = np.random.default_rng(19)
    parts = []

    def run_at(t, n):
        # n events at one time, one row, one polarity, x rising: VECT_12 words.
        x0 = int(rng.integers(0, W - 2 * n))
        xs = x0 + np.cumsum(rng.integers(1, 3, n)) - 1
        parts.append(np.c_[np.full(n, t), xs, np.full(n, rng.integers(0, H)), np.full(n, rng.integers(0, 2))])

    def singles(t):
        t = np.asarray(t, dtype=np.int64)
        parts.append(np.c_[t, rng.integers(0, W, t.size), rng.integers(0, H, t.size), rng.integers(0, 2, t.size)])

    for base in [0, ROLL - 40_000, ROLL + 30_000_000]:
        ts = np.sort(base + rng.integers(0, 80_000, 3000))
        for k, t in enumerate(ts):
            singles([t])
            if k % 50 == 0:
                run_at(t, int(rng.integers(2, 12)))
        # Exact multiples of 4096 (each right after a later-in-the-period event), and the
        # last microsecond before them.
        first = -(-base // 4096) * 4096
        mult = first + 4096 * np.arange(0, 80_000 // 4096)
        singles(mult)
        singles(mult - 1)
        singles(mult + 1)
    singles([ROLL - 1, ROLL, ROLL, ROLL + 1, 2 * ROLL, 2 * ROLL + 4096])
    run_at(ROLL, 7)
    ev = np.concatenate(parts).astype(np.int64)
    ev = ev[ev[:, 0] >= 0]
    ev = ev[np.argsort(ev[:, 0], kind="stable")]
    return {"t": ev[:, 0], "x": ev[:, 1], "y": ev[:, 2], "p": ev[:, 3]}


def monotone_low_events():
    """Events whose EVT 3.0 low part (t mod 4096) never goes back: exact multiples of 4096
    first (low 0), then non-decreasing lows, across the 2^24 rollover."""
    k = np.arange(0, 40)
    t = np.r_[4096 * k, ROLL - 4096 * 3 + 0, ROLL - 4096 * 2 + 5, ROLL - 4096 + 5, ROLL + 9, ROLL + 4096 + 9,
              ROLL + 4096 * 7 + 300, ROLL + 4096 * 8 + 4095]
    t = np.sort(np.r_[t, t[::3]])
    n = t.size
    return {"t": t, "x": (np.arange(n) * 37) % W, "y": (np.arange(n) * 11) % H, "p": np.arange(n) % 2}


def write_csv(path, ev):
    np.savetxt(path, np.c_[ev["t"], ev["x"], ev["y"], ev["p"]], fmt="%d", delimiter=",",
               header="t,x,y,p", comments="")


def convert(tmp_path, ev, name, *extra):
    src = tmp_path / "in.csv"
    if not src.exists():
        write_csv(src, ev)
    out = tmp_path / name
    r = run_snowkey("convert", src, out, "--width", W, "--height", H, *extra)
    n = len(ev["t"])
    assert f"{n} events decoded, {n} written" in r.stderr, r.stderr
    return out


def raw_body(path):
    """Bytes after the `%` header (which snowkey ends with `% end`)."""
    data = pathlib.Path(path).read_bytes()
    pos = 0
    while data[pos:pos + 1] == b"%":
        end = data.index(b"\n", pos) + 1
        line, pos = data[pos:end], end
        if line.strip() == b"% end":
            break
    return data[pos:]


def evt3_reference_times(path, rule):
    """Per-event times of an EVT 3.0 file, by `rule`:
    - "keep-low": a TIME_HIGH keeps the low part (event_camera_codecs, expelliarmus);
    - "openeb": a TIME_HIGH that changes the high part resets the low part to 0
      (openeb's evt3_decoder.h);
    - "expelliarmus": keep-low plus its low-overflow rule (src/evt3.c: a TIME_LOW below the
      previous TIME_LOW adds 4096 us; any TIME_HIGH back-step adds 2^24 us).
    TIME_HIGH rollover: a back-step of 2048 or more (openeb; the writer never steps back
    otherwise). Also returns the word types."""
    w = np.frombuffer(raw_body(path), dtype="<u2")
    typ = (w >> 12).astype(np.int64)
    val = (w & 0xFFF).astype(np.int64)
    first = np.flatnonzero(typ == 8)[0]
    typ, val = typ[first:], val[first:]
    n = typ.size
    idx = np.arange(n)
    is_high, is_low = typ == 8, typ == 6
    hv = val[is_high]
    if rule == "expelliarmus":
        loops = np.cumsum(np.r_[False, hv[1:] < hv[:-1]])
    else:
        loops = np.cumsum(np.r_[False, (hv[:-1] - hv[1:]) >= 2048])
    high = (loops * 4096 + hv)[np.cumsum(is_high) - 1] << 12
    last_low = np.maximum.accumulate(np.where(is_low, idx, -1))
    low = np.where(last_low >= 0, val[np.maximum(last_low, 0)], 0)
    if rule == "openeb":
        changed = np.zeros(n, dtype=bool)
        hi_pos = np.flatnonzero(is_high)
        changed[hi_pos] = np.r_[True, hv[1:] != hv[:-1]]
        last_change = np.maximum.accumulate(np.where(changed, idx, -1))
        low = np.where(last_low > last_change, low, 0)
    t_word = high + low
    if rule == "expelliarmus":
        lv = val[is_low]
        low_ovfs = np.cumsum(np.r_[False, lv[1:] < lv[:-1]])
        t_word = t_word + 4096 * np.where(last_low >= 0, np.r_[0, low_ovfs][np.cumsum(is_low)], 0)
    bits = lambda v, k: sum((v >> i) & 1 for i in range(k))
    count = np.select([typ == 2, typ == 4, typ == 5], [1, bits(val, 12), bits(val & 0xFF, 8)], 0)
    return np.repeat(t_word, count), typ


def read_wizard(path, encoding):
    ev = Wizard(encoding=encoding, fpath=str(path)).read()
    return {k: ev[k].astype(np.int64) for k in "txyp"}


def assert_events(got, want, keys="txyp", what=""):
    assert len(got["t"]) == len(want["t"]), what
    for k in keys:
        np.testing.assert_array_equal(got[k], np.asarray(want[k], dtype=np.int64), err_msg=f"{what}: {k}")


def hard_cases(t):
    """How many events sit on an exact multiple of 4096 right after an event with a
    non-zero low part, and whether the 2^24 rollover is crossed by events on both sides."""
    t = np.asarray(t)
    after_low = int(np.sum((t[1:] % 4096 == 0) & (t[:-1] % 4096 != 0)))
    return after_low, bool(np.any(t == ROLL) and np.any(t == ROLL - 1))


def check_evt3(path, want):
    ex = read_wizard(path, "evt3")
    assert_events(ex, want, "xyp", f"{path.name}: expelliarmus x, y, p, order")
    keep, typ = evt3_reference_times(path, "keep-low")
    openeb, _ = evt3_reference_times(path, "openeb")
    np.testing.assert_array_equal(keep, want["t"], err_msg="keep-low decoder times")
    np.testing.assert_array_equal(openeb, want["t"], err_msg="openeb decoder times")
    # The writer's rule itself: every TIME_HIGH is immediately followed by a TIME_LOW.
    hi = np.flatnonzero(typ == 8)
    assert hi.size > 0 and hi[-1] + 1 < typ.size
    assert np.all(typ[hi + 1] == 6), "a TIME_HIGH without a TIME_LOW right after it"
    # expelliarmus' times are its low-overflow rule applied to these words (see the module
    # docstring); if this fails, expelliarmus changed and its t can be compared directly.
    model, _ = evt3_reference_times(path, "expelliarmus")
    np.testing.assert_array_equal(ex["t"], model, err_msg="expelliarmus no longer follows src/evt3.c's rule")
    return typ


def test_evt3_writer_reads_the_same_with_every_decoder_rule(tmp_path):
    # Before the fix (no TIME_LOW after a TIME_HIGH when the new low part is 0) the
    # keep-low decoder read each exact multiple after a non-zero low 4095 us late.
    ev = crafted_events()
    t = ev["t"]
    after_low, rollover = hard_cases(t)
    assert after_low >= 20 and rollover
    assert np.all(np.diff(t) >= 0) and t.max() < 1 << 32
    assert np.any(t > ROLL + 30_000_000), "a gap longer than the 8.4 s TIME_HIGH step"
    out = convert(tmp_path, ev, "out.raw")
    typ = check_evt3(out, ev)
    assert np.sum(typ == 4) >= 50, "the stream should use VECT_12 words"


def test_expelliarmus_reads_evt3_times_where_its_rule_holds(tmp_path):
    ev = monotone_low_events()
    lows = ev["t"] % 4096
    assert np.all(np.diff(lows) >= 0), "lows must never go back for expelliarmus' rule to hold"
    assert np.any(ev["t"] == ROLL - 4096 * 3) and np.any(ev["t"] > ROLL)
    out = convert(tmp_path, ev, "mono.raw")
    assert_events(read_wizard(out, "evt3"), ev, what="expelliarmus EVT 3.0")
    check_evt3(out, ev)


def test_evt2_and_dat_writers_read_by_expelliarmus(tmp_path):
    ev = crafted_events()
    assert_events(read_wizard(convert(tmp_path, ev, "out2.raw", "--to", "evt2"), "evt2"), ev, what="EVT 2.0")
    dat = convert(tmp_path, ev, "out.dat")
    assert_events(read_wizard(dat, "dat"), ev, what="DAT")
    # The DAT layout by hand: `%` header, type byte 0x0C (CD), size byte 8, then records
    # u32 t, u32 (x bits 0-13, y bits 14-27, p bits 28-31).
    data = dat.read_bytes()
    pos = 0
    header = []
    while data[pos:pos + 1] == b"%":
        end = data.index(b"\n", pos) + 1
        header.append(data[pos:end].decode())
        pos = end
    assert f"% Width {W}\n" in header and f"% Height {H}\n" in header, header
    assert data[pos:pos + 2] == bytes([0x0C, 8])
    rec = np.frombuffer(data[pos + 2:], dtype=[("t", "<u4"), ("w", "<u4")])
    got = {"t": rec["t"], "x": rec["w"] & 0x3FFF, "y": (rec["w"] >> 14) & 0x3FFF, "p": rec["w"] >> 28}
    assert_events({k: v.astype(np.int64) for k, v in got.items()}, ev, what="DAT by hand")


def test_simulated_snow_raw_reads_like_its_npz(tmp_path):
    args = ["--width", W, "--height", H, "--duration-ms", "120", "--seed", "11"]
    raw, npz = tmp_path / "snow.raw", tmp_path / "snow.npz"
    run_snowkey("simulate", "snow", "--out", raw, *args)
    run_snowkey("simulate", "snow", "--out", npz, *args)
    with np.load(npz) as z:
        want = {k: z[k].astype(np.int64) for k in "txyp"}
    after_low, _ = hard_cases(want["t"])
    assert len(want["t"]) > 100_000 and after_low >= 10, (len(want["t"]), after_low)
    check_evt3(raw, want)


def test_npy_npz_and_csv_writers_read_by_numpy_and_csv(tmp_path):
    ev = crafted_events()
    arr = np.load(convert(tmp_path, ev, "out.npy"))
    assert arr.dtype.names is not None and set("txyp") <= set(arr.dtype.names)
    assert arr.dtype["t"] == np.int64 and arr.shape == (len(ev["t"]),)
    assert_events({k: arr[k].astype(np.int64) for k in "txyp"}, ev, what="npy")
    with np.load(convert(tmp_path, ev, "out.npz")) as z:
        assert {k: z[k].dtype for k in "xytp"} == {"x": np.uint16, "y": np.uint16, "t": np.int64, "p": np.uint8}
        assert all(z[k].ndim == 1 for k in "xytp")
        assert_events({k: z[k].astype(np.int64) for k in "txyp"}, ev, what="npz")
    with open(convert(tmp_path, ev, "out.csv"), newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "x", "y", "p"]
    body = np.array(rows[1:], dtype=np.int64)
    assert_events({"t": body[:, 0], "x": body[:, 1], "y": body[:, 2], "p": body[:, 3]}, ev, what="csv")


def test_hdf5_compression_choices_read_by_h5py_and_hdf5plugin(tmp_path, fixtures):
    """Every --compression of an .h5 output (chunks compressed by snowkey and written with
    H5Dwrite_chunk) reads with h5py + hdf5plugin as the same events, and the file records
    the standard filter: Blosc 32001 with hdf5-blosc's cd_values (clevel, shuffle, codec:
    zstd 5, lz4 1), gzip (filter 1), or none."""
    import h5py
    import hdf5plugin  # noqa: F401  (registers the Blosc filter)

    raw = fixtures / "prophesee" / "evk3_gen41_evt3.raw"
    ref = None
    for c, want in [("none", None), ("zstd:2", (32001, 2, 5)), ("zstd:5", (32001, 5, 5)),
                    ("lz4", (32001, 5, 1)), ("gzip:4", (1, 4, None))]:
        out = tmp_path / f"{c.replace(':', '_')}.h5"
        run_snowkey("convert", str(raw), str(out), "--compression", c)
        with h5py.File(out, "r") as f:
            cols = {k: f["events/" + k][:] for k in "xytp"}
            dcpl = f["events/t"].id.get_create_plist()
            if want is None:
                assert dcpl.get_nfilters() == 0
            else:
                fid, _, cd, _ = dcpl.get_filter(0)
                assert fid == want[0]
                if fid == 32001:
                    assert cd[2] == 4 and cd[3] == 4 * 16384  # typesize, chunk bytes
                    assert (cd[4], cd[5], cd[6]) == (want[1], 1, want[2])
                else:
                    assert cd[0] == want[1]
        if ref is None:
            ref = cols
        for k in "xytp":
            np.testing.assert_array_equal(cols[k], ref[k], err_msg=f"{c}: {k}")
