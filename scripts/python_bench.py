"""Figures of the Python package (docs/performance.md, issue 13).

    python scripts/python_bench.py [--out DIR] [--rounds N] [--passes P]

(a) `snowkey.Dataset(recipe, "train")[i]` (hashes=False, as in a training loop; also with
    metrics=False) in this process, and in `multiprocessing` pools of 1 and 2 forked workers
    (metrics=False), against reading the
    same samples from the dataset `snowkey generate` wrote, with EVSnow's loader conventions
    (h5py events, PNG decode of masked / gt / haze images and mask, voxel .npy). The recipe
    is recipes/demo.toml reduced by python/tests/reduced_recipe.py (2 train sequences of 2
    frames, 1 scene of 3 frames, 1 snow clip of 300 ms, same keys otherwise); depth "known".
(b) Call overhead: `snowkey.composite` on ~10 k events (5 k background + 5 k snow from the
    DSEC fixture) against `snowkey::composite::composite` timed in-process by
    `cargo run --release --example composite_call` on the same windows.
Measurements alternate within each round, each over P passes of the samples (default 5:
about a second each; a single pass of 4 samples lasted ~0.2 s for the file loader, whose
rate then came out 30-40 % low); the script prints per-round rates and ratios.
Needs the release binary (target/release/snowkey), the installed package, h5py, Pillow.
"""
import argparse
import multiprocessing as mp
import os
import pathlib
import statistics
import subprocess
import sys
import time

import h5py
import numpy as np
from PIL import Image

import snowkey

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "python" / "tests"))
from reduced_recipe import reduced_recipe_text  # noqa: E402  (the tests' recipe reduction)

FIXTURES = pathlib.Path(os.environ.get("SNOWKEY_FIXTURES", "/work/shared/fixtures"))
DSEC_H5 = FIXTURES / "dsec" / "zurich_synth_00_a" / "events" / "left" / "events.h5"


def reduced_recipe() -> str:
    """2 train sequences of 2 frames (4 samples), 1 test sequence, 3-frame scenes, one
    300 ms snow clip per split at the demo's sensor size and snowfall."""
    return reduced_recipe_text(train_sequences=2, test_sequences=1, train_frames=2, test_frames=2,
                               clip_ms=300)


def load_files(out: pathlib.Path, seq: str, name: str) -> dict:
    """One sample as EVSnow's loader reads it (plus the events and mask)."""
    d = out / "train" / seq
    with h5py.File(d / "events" / f"events_{name}.h5", "r") as f:
        ev = {k: f[k][()] for k in ["x", "y", "t", "p", "label"]}
    return {
        "masked_image": np.asarray(Image.open(d / "masked_images" / f"{name}.png").convert("RGB")),
        "gt_image": np.asarray(Image.open(d / "gt_images" / f"{name}.png").convert("RGB")),
        "haze_image": np.asarray(Image.open(d / "haze_images" / f"{name}.png").convert("RGB")),
        "mask": np.asarray(Image.open(d / "mask" / f"{name}.png")),
        "events": ev,
        "voxel": np.load(d / "voxel" / f"events_{name}.npy"),
    }


_DS = None


def _init(ds):
    global _DS
    _DS = ds


def _get(i):
    return len(_DS[i]["events"])


def rate(fn, n):
    """(samples per second of wall time, CPU seconds of this process per sample)."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return n / (time.perf_counter() - t), (time.process_time() - c) / n


def bench_dataset(out: pathlib.Path, rounds: int, passes: int):
    recipe = out.parent / "bench.toml"
    recipe.write_text(reduced_recipe())
    if not (out / "manifest.json").exists():
        t = time.perf_counter()
        subprocess.run([str(REPO / "target" / "release" / "snowkey"), "generate", str(recipe),
                        "--out", str(out), "--jobs", "2"], check=True, capture_output=True)
        print(f"generate: {time.perf_counter() - t:.1f} s")
    t = time.perf_counter()
    full = snowkey.Dataset(recipe, "train", cache=out, hashes=False)
    full[0]  # warm: scenes, snow clips (simulated once into the cache) and depth
    print(f"first sample (clip simulation or clip cache): {time.perf_counter() - t:.1f} s")
    ds = snowkey.Dataset(recipe, "train", cache=out, hashes=False, metrics=False)
    names = ds.names()
    n = len(ds)
    for s, m in names:  # warm the file loader too (h5py and Pillow's first calls, page cache)
        load_files(out, s, m)
    print(f"(a) {n} train samples, 640 x 480; samples/s per round (CPU s per sample, this process)")
    ctx = mp.get_context("fork")
    with ctx.Pool(1, initializer=_init, initargs=(ds,)) as p1, \
         ctx.Pool(2, initializer=_init, initargs=(ds,)) as p2:
        p1.map(_get, range(n))
        p2.map(_get, range(n))
        rows = []
        for r in range(rounds):
            each = [i for _ in range(passes) for i in range(n)]
            k = len(each)
            f, fc = rate(lambda: [load_files(out, *names[i]) for i in each], k)
            a, ac = rate(lambda: [full[i] for i in each], k)
            b, bc = rate(lambda: [ds[i] for i in each], k)
            w1, _ = rate(lambda: p1.map(_get, each, chunksize=1), k)
            w2, _ = rate(lambda: p2.map(_get, each, chunksize=1), k)
            rows.append((f, a, b, w1, w2, fc, ac, bc))
            print(f"  round {r}: files {f:.2f} ({fc:.3f})  on-the-fly {a:.2f} ({ac:.3f})"
                  f"  metrics=False {b:.2f} ({bc:.3f})  pool(1) {w1:.2f}  pool(2) {w2:.2f}"
                  f"  | on-the-fly/files {a / f:.2f}, metrics=False {b / f:.2f}  pool(2)/pool(1) {w2 / w1:.2f}"
                  f"  CPU ratio files/metrics=False {fc / bc:.2f}")
    med = statistics.median
    print(f"  median ratios: on-the-fly/files {med([r[1] / r[0] for r in rows]):.2f}, "
          f"metrics=False/files {med([r[2] / r[0] for r in rows]):.2f}, "
          f"pool(2)/pool(1) {med([r[4] / r[3] for r in rows]):.2f}, "
          f"pool(2)/in-process {med([r[4] / r[2] for r in rows]):.2f}, "
          f"CPU per sample files/metrics=False {med([r[5] / r[7] for r in rows]):.2f}")


def bench_call(rounds: int, reps: int = 50):
    ev, size = snowkey.read_events(DSEC_H5)
    t = ev["t"]
    b0, b1 = int(t[0]), int(t[5000])
    s1 = int(t[10000])
    bg = ev[(t >= b0) & (t < b1)]
    snow = ev[(t >= b1) & (t < s1)].copy()
    snow["t"] += b0 - b1
    w, h = size
    lum = np.full((h, w), 0.3)
    subprocess.run(["cargo", "build", "--release", "-q", "--example", "composite_call"], cwd=REPO, check=True)
    exe = os.environ.get("CARGO_TARGET_DIR", str(REPO / "target")) + "/release/examples/composite_call"
    print(f"(b) composite on {len(bg)} + {len(snow)} events, median of {reps} calls (µs)")
    ratios = []
    for r in range(rounds):
        o = subprocess.run([exe, str(DSEC_H5), str(b0), str(b1), str(b1), str(s1), str(reps)],
                           check=True, capture_output=True, text=True).stdout.split()
        rust_us, rust_out = float(o[5]), int(o[3])
        times = []
        for _ in range(reps):
            t0 = time.perf_counter()
            res, _counts = snowkey.composite(bg, snow, lum, 0.8)
            times.append((time.perf_counter() - t0) * 1e6)
        assert len(res) == rust_out, (len(res), rust_out)
        py_us = statistics.median(times)
        ratios.append(py_us / rust_us)
        print(f"  round {r}: python {py_us:.0f}  rust {rust_us:.0f}  ratio {py_us / rust_us:.2f}")
    print(f"  median ratio python/rust {statistics.median(ratios):.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/snowkey-python-bench/out", help="generated dataset (reused if present)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--passes", type=int, default=5, help="passes over the samples per measurement")
    a = ap.parse_args()
    for name in ("rounds", "passes"):
        if getattr(a, name) < 1:
            ap.error(f"--{name} {getattr(a, name)}: must be at least 1")
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    bench_call(a.rounds)
    bench_dataset(out, a.rounds, a.passes)
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
