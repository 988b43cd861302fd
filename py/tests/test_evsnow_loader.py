"""Read a `snowkey generate` dataset exactly as EVSnow's training loader (uzh-rpg/EVSnow) does.

The dataset is generated in tmp_path from a tiny recipe over the DSEC fixture with simulated
snow. Checks: sorted masked_images / gt_images pairing per sequence, RGB 640x480 PNGs,
per-sample HDF5 with root datasets x, y, t, p, label, the voxel .npy equal to EVSnow's
voxel rule recomputed in numpy from the h5 events (spec/formats.md "Voxel grid"), 0/255
masks and haze.A / haze.beta in the meta JSON.
"""
import json
import os

import h5py
import numpy as np
import pytest
from PIL import Image

import conftest

B = 10
H, W = 480, 640


RECIPE = conftest.fixture_recipe("evsnow-loader", 5, (1, 2), (1, 1), 300)


def evsnow_voxel(x, y, t, p):
    """EVSnow's voxel rule (preprocess.py / event_utils.py), written from the spec."""
    grid = np.zeros((H, W, B), dtype=np.float32)
    if len(t) == 0:
        return grid
    order = np.argsort(t, kind="stable")
    x, y, t, p = x[order], y[order], t[order], p[order]
    keep = t <= t[0] + 10000
    x, y, t, p = x[keep], y[keep], t[keep], p[keep]
    if int(p.astype(np.int64).sum()) == 0:
        return grid
    pol = np.where(p > 0, 1.0, -1.0).astype(np.float32)
    t0, t1 = float(t[0]), float(t[-1])
    den = t1 - t0 if t1 != t0 else 1.0
    t_norm = (B - 1) * (t.astype(np.float64) - t0) / den
    lo = np.floor(t_norm).astype(np.int64)
    xi, yi = x.astype(np.int64), y.astype(np.int64)
    np.add.at(grid, (yi, xi, lo), pol)
    hi = lo + 1
    ok = hi < B
    np.add.at(grid, (yi[ok], xi[ok], hi[ok]), pol[ok])
    return grid


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    seq = conftest.fixture_seq()
    d = tmp_path_factory.mktemp("evsnow")
    (d / "seqs").mkdir()
    for n in ["zurich_synth_00_a", "zurich_synth_00_b"]:
        os.symlink(seq, d / "seqs" / n)
    recipe = d / "r.toml"
    recipe.write_text(RECIPE)
    out = d / "out"
    r = conftest.run_snowkey("generate", recipe, "--out", out, check=False, cwd=d)
    assert r.returncode == 0, f"generate failed:\n{r.stderr}"
    return out


def sequences(out):
    seqs = []
    for split in ["train", "test"]:
        seqs += sorted(p for p in (out / split).iterdir() if p.is_dir())
    return seqs


def test_layout_pairs_images_as_the_loader_does(dataset):
    seqs = sequences(dataset)
    assert len(seqs) == 2
    total = 0
    for seq in seqs:
        masked = sorted(os.listdir(seq / "masked_images"))
        gt = sorted(os.listdir(seq / "gt_images"))
        assert masked == gt and len(masked) > 0, seq
        for name in masked:
            assert name.endswith(".png")
            for sub in ["masked_images", "gt_images"]:
                im = Image.open(seq / sub / name)
                assert im.mode == "RGB" and im.size == (W, H), (seq, sub, name, im.mode, im.size)
            stem = name[:-4]
            assert (seq / "events" / f"events_{stem}.h5").is_file()
            assert (seq / "voxel" / f"events_{stem}.npy").is_file()
            total += 1
        a = np.asarray(Image.open(seq / "masked_images" / masked[0]), dtype=np.int32)
        b = np.asarray(Image.open(seq / "gt_images" / masked[0]), dtype=np.int32)
        assert np.abs(a - b).sum() > 0, f"{seq}: masked image equals ground truth (no snow)"
    assert total == 3


def test_h5_events_at_root_and_voxel_matches_evsnow_rule(dataset):
    nonzero = 0
    for seq in sequences(dataset):
        for name in sorted(os.listdir(seq / "masked_images")):
            stem = name[:-4]
            with h5py.File(seq / "events" / f"events_{stem}.h5", "r") as f:
                for k in ["x", "y", "t", "p", "label"]:
                    assert k in f and isinstance(f[k], h5py.Dataset), (seq, stem, k)
                x, y, t, p, label = (f[k][()] for k in ["x", "y", "t", "p", "label"])
            n = len(t)
            assert n > 0 and all(len(a) == n for a in (x, y, p, label))
            assert x.max() < W and y.max() < H
            assert set(np.unique(p)) <= {0, 1} and set(np.unique(label)) <= {0, 1}
            assert (label == 1).any() and (label == 0).any(), (seq, stem)
            vox = np.load(seq / "voxel" / f"events_{stem}.npy")
            assert vox.shape == (H, W, B) and vox.dtype == np.float32
            want = evsnow_voxel(x, y, t, p)
            diff = np.argwhere(vox != want)
            assert len(diff) == 0, f"{seq}/{stem}: {len(diff)} cells differ, first {diff[:5].tolist()}"
            nonzero += int(np.count_nonzero(vox))
    assert nonzero > 0


def test_masks_binary_and_meta_has_haze(dataset):
    for seq in sequences(dataset):
        for name in sorted(os.listdir(seq / "masked_images")):
            m = np.asarray(Image.open(seq / "mask" / name))
            assert m.shape[:2] == (H, W)
            assert set(np.unique(m).tolist()) <= {0, 255}, (seq, name)
            meta = json.loads((seq / "meta" / f"{name[:-4]}.json").read_text())
            assert meta["name"] == name[:-4]
            a, beta = meta["haze"]["A"], meta["haze"]["beta"]
            assert isinstance(a, float) and isinstance(beta, float) and beta >= 0
