#!/usr/bin/env python3
"""Why the model-based baseline gains little on simulated snow: a measured ablation.

The baseline (spec/baseline.md, `snowkey desnow`) undoes a flake by `ln I_b = ln I_r + C S(x)`,
with `S(x)` the lowest prefix sum of the pixel's signed snow polarities. Snow recorded (or
simulated) in front of a black screen makes `|S(x)|` count the flake's contrast against black,
`ln(b / black)`, not against the scene it covers, `ln(L_occ / L_haze)`. This script measures, on
a generated EVSnow-layout dataset, over the occluded pixels of every sample:

- `needed`: the log correction that would restore the hazy image, `ln(Z + eps) - ln(I_haze + eps)`
  from `masked_images` (Z) and `haze_images` (mean of R, G, B, encoded values / 255);
- `applied`: what the baseline applies there, `C |S(x)|` from the sample's own snow events
  (label 1) in `[window.t0, window.t0 + 5 ms)` (the baseline's window), `C` from meta;
- the same `applied` from all events (labels ignored: what the baseline really sees).

and prints the medians and the median ratio applied / needed, per split and overall.
Usage: scripts/baseline_ablation.py DATASET [--window-us 5000]
"""

import argparse
import glob
import json
import os
import sys

import h5py
import numpy as np
from PIL import Image

EPS = 1e-3


def lowest_prefix(x, y, t, p, w, h):
    """Per pixel, the lowest prefix sum (<= 0) of +1/-1 polarities in time order."""
    order = np.lexsort((t, y.astype(np.int64) * w + x))
    pix = (y.astype(np.int64) * w + x)[order]
    s = np.where(p[order] > 0, 1, -1).astype(np.int64)
    out = np.zeros(w * h, dtype=np.int64)
    if len(pix) == 0:
        return out
    starts = np.r_[0, np.flatnonzero(np.diff(pix)) + 1]
    c = np.cumsum(s)
    base = np.repeat(c[starts] - s[starts], np.diff(np.r_[starts, len(pix)]))
    c = c - base
    mins = np.minimum.reduceat(c, starts)
    out[pix[starts]] = np.minimum(mins, 0)
    return out


def sample(root, split, seq, name, window_us):
    d = os.path.join(root, split, seq)
    meta = json.load(open(os.path.join(d, "meta", name + ".json")))
    z = np.asarray(Image.open(os.path.join(d, "masked_images", name + ".png")).convert("RGB"), dtype=np.float64) / 255
    hz = np.asarray(Image.open(os.path.join(d, "haze_images", name + ".png")).convert("RGB"), dtype=np.float64) / 255
    mask = np.asarray(Image.open(os.path.join(d, "mask", name + ".png")).convert("L")) > 127
    h, w = mask.shape
    f = h5py.File(os.path.join(d, "events", "events_" + name + ".h5"), "r")
    x, y, t, p, lab = (f[k][:] for k in ("x", "y", "t", "p", "label"))
    t0 = meta["window"]["t0"]
    c = meta["composite"]["contrast"]
    sel = (t >= t0) & (t < t0 + window_us)
    needed = np.log(z.mean(axis=2) + EPS) - np.log(hz.mean(axis=2) + EPS)
    snow = sel & (lab == 1)
    applied_snow = c * -lowest_prefix(x[snow], y[snow], t[snow], p[snow], w, h).reshape(h, w)
    applied_all = c * -lowest_prefix(x[sel], y[sel], t[sel], p[sel], w, h).reshape(h, w)
    m = mask & (np.abs(needed) > 1e-6)
    return needed[m], applied_snow[m], applied_all[m]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--window-us", type=int, default=5000)
    a = ap.parse_args()
    per = {}
    for mp in sorted(glob.glob(os.path.join(a.dataset, "*", "*", "meta", "*.json"))):
        parts = mp.split(os.sep)
        split, seq, name = parts[-4], parts[-3], os.path.splitext(parts[-1])[0]
        per.setdefault(split, []).append(sample(a.dataset, split, seq, name, a.window_us))
    if not per:
        sys.exit(f"{a.dataset}: no samples (meta/*.json) found")
    rows = list(per.items()) + [("all", [s for v in per.values() for s in v])]
    print("scope | occluded px | median needed | corrected (snow ev.) | median applied/needed there | corrected (all ev.) | median applied/needed there")
    for scope, ss in rows:
        nd = np.concatenate([s[0] for s in ss])
        sn = np.concatenate([s[1] for s in ss])
        al = np.concatenate([s[2] for s in ss])
        out = [scope, str(len(nd)), f"{np.median(nd):.3f}"]
        for ap_ in (sn, al):
            sel = (ap_ > 0) & (nd > 0)
            frac = (ap_ > 0).mean()
            r = np.median(ap_[sel] / nd[sel]) if sel.any() else float("nan")
            out += [f"{100 * frac:.1f} %", f"{r:.2f}"]
        print(" | ".join(out))


if __name__ == "__main__":
    main()
