"""Train-loop shape with snow composited on the fly: `python examples/python_dataset.py`.

Builds the demo recipe's train split as a map-style dataset, draws two epochs of sample 0
(same background frame, new snow and haze), builds EVSnow's input/target tensors, and
reads the samples through multiprocessing workers as a DataLoader would.
"""
import multiprocessing as mp
import pathlib
import sys

import numpy as np

import snowkey

RECIPE = pathlib.Path(__file__).resolve().parents[1] / "recipes" / "demo.toml"


def first_event_count(args):
    ds, i = args
    return len(ds[i]["events"])


def main(cache=None):
    ds = snowkey.Dataset(RECIPE, "train", cache=cache, hashes=False)
    print(ds, "samples:", len(ds))
    s0 = ds[0]
    ds.set_epoch(1)
    s1 = ds[0]
    print("epoch 0:", s0["meta"]["haze"], len(s0["events"]), "events")
    print("epoch 1:", s1["meta"]["haze"], len(s1["events"]), "events")
    assert np.array_equal(s0["gt_image"], s1["gt_image"])  # same background frame
    x, y = snowkey.evsnow_tensors(s1)
    print("EVSnow input", x.shape, x.dtype, "target", y.shape)
    with mp.get_context("spawn").Pool(2) as pool:
        print("events per sample (2 workers):", pool.map(first_event_count, [(ds, i) for i in range(len(ds))]))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
