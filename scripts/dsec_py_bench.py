#!/usr/bin/env python3
"""Windowed DSEC reads the DSEC way: h5py + hdf5plugin and the official EventSlicer
algorithm (uzh-rpg/DSEC scripts/utils/eventslicer.py), for comparison with snowkey's
criterion bench `dsec_io` on the same file.

    scripts/dsec_py_bench.py FILE.h5 [--window-ms 50] [--seconds 3] [--json]

Reads consecutive windows from the start of the file (wrapping around) for about
`--seconds` and prints events/s and windows/s. The slicer's one deviation: a window whose
end lies past `ms_to_idx` is clamped to the last event (the official code returns None);
the bench only asks for windows inside the file, so this never triggers.
"""
import argparse
import json
import math
import time

import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter)
import numpy as np


class EventSlicer:
    """The official slicer: ms_to_idx lookup, conservative read of t, refine, read x/y/p."""

    def __init__(self, h5f):
        self.events = {k: h5f[f"events/{k}"] for k in ["p", "x", "y", "t"]}
        self.ms_to_idx = np.asarray(h5f["ms_to_idx"], dtype="int64")
        self.t_offset = int(h5f["t_offset"][()]) if "t_offset" in h5f else 0
        self.t_final = int(self.events["t"][-1]) + self.t_offset

    def ms2idx(self, ms):
        if ms >= self.ms_to_idx.size:
            return None
        return self.ms_to_idx[ms]

    def get_events(self, t_start_us, t_end_us):
        assert t_start_us < t_end_us
        t_start_us -= self.t_offset
        t_end_us -= self.t_offset
        t_start_ms = math.floor(t_start_us / 1000)
        t_end_ms = math.ceil(t_end_us / 1000)
        i0 = self.ms2idx(t_start_ms)
        i1 = self.ms2idx(t_end_ms)
        if i1 is None:
            i1 = self.events["t"].shape[0]
        if i0 is None:
            return None
        t_cons = np.asarray(self.events["t"][i0:i1])
        # get_time_indices_offsets (numba binary search in the original): first index with
        # t >= start, first index with t >= end.
        a = int(np.searchsorted(t_cons, t_start_us, side="left"))
        b = int(np.searchsorted(t_cons, t_end_us, side="left"))
        # numpy 1.x promoted uint32 + int to int64 here; numpy 2 needs it spelled out.
        ev = {"t": t_cons[a:b].astype(np.int64) + self.t_offset}
        for k in ["p", "x", "y"]:
            ev[k] = np.asarray(self.events[k][i0 + a:i0 + b])
            assert ev[k].size == ev["t"].size
        return ev


def run(path, window_ms, seconds):
    with h5py.File(path, "r") as f:
        s = EventSlicer(f)
        t_first = int(f["events/t"][0]) + s.t_offset
        span = s.t_final - t_first
        w = window_ms * 1000
        nwin = max(1, span // w)
        n_ev = n_win = 0
        start = time.perf_counter()
        k = 0
        while True:
            t0 = t_first + (k % nwin) * w
            ev = s.get_events(t0, t0 + w)
            n_ev += ev["t"].size
            n_win += 1
            k += 1
            el = time.perf_counter() - start
            if el >= seconds:
                break
        return {"file": str(path), "window_ms": window_ms, "windows": n_win, "events": n_ev,
                "seconds": el, "events_per_s": n_ev / el, "windows_per_s": n_win / el}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--window-ms", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    r = run(a.file, a.window_ms, a.seconds)
    if a.json:
        print(json.dumps(r))
    else:
        print(f"python h5py+hdf5plugin, {a.window_ms} ms windows: {r['events_per_s'] / 1e6:.1f} Mev/s "
              f"({r['windows_per_s']:.1f} windows/s, {r['windows']} windows in {r['seconds']:.2f} s)")


if __name__ == "__main__":
    main()
