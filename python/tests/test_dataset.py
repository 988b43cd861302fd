"""Dataset(epoch=0) equals `snowkey generate` output; other epochs; pickling; workers;
threads; evsnow_tensors; Recipe and generate."""
import json
import multiprocessing as mp
import pickle
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np
import pytest
from PIL import Image

import snowkey
from conftest import REPO, run_snowkey

KEYS = ["masked_image", "gt_image", "haze_image", "mask", "depth", "events", "voxel"]


def files_of(out, meta):
    seq = out / meta["split"] / meta["sequence"]
    n = meta["name"]
    with h5py.File(seq / "events" / f"events_{n}.h5", "r") as f:
        ev = {k: f[k][()] for k in ["x", "y", "t", "p", "label"]}
    return {
        "masked_image": np.asarray(Image.open(seq / "masked_images" / f"{n}.png")),
        "gt_image": np.asarray(Image.open(seq / "gt_images" / f"{n}.png")),
        "haze_image": np.asarray(Image.open(seq / "haze_images" / f"{n}.png")),
        "mask": np.asarray(Image.open(seq / "mask" / f"{n}.png")),
        "events": ev,
        "voxel": np.load(seq / "voxel" / f"events_{n}.npy"),
        "meta": json.loads((seq / "meta" / f"{n}.json").read_text()),
    }


def same(a, b):
    for k in KEYS:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert a["meta"] == b["meta"]


@pytest.mark.parametrize("split", ["train", "test"])
def test_epoch0_equals_generate_byte_for_byte(small_dataset, split):
    recipe, out = small_dataset
    # generate left its simulated clips in the shared cache (docs/cluster.md; the reduced
    # recipe's `[background.synthetic] cache`, next to it)...
    cached = lambda: sorted(recipe.parent.glob("**/clips/*.h5"))
    before = cached()
    assert before, "generate's snow clips are in the shared cache"
    ds = snowkey.Dataset(recipe, split, cache=out)
    manifest = json.loads((out / "manifest.json").read_text())
    names = [(s["sequence"], s["name"]) for s in manifest["samples"] if s["split"] == split]
    assert ds.names() == names and len(ds) == len(names) > 0
    for i in range(len(ds)):
        s = ds[i]
        f = files_of(out, s["meta"])
        for k in ["masked_image", "gt_image", "haze_image", "mask", "voxel"]:
            assert s[k].dtype == f[k].dtype and s[k].shape == f[k].shape, k
            assert s[k].tobytes() == f[k].tobytes(), k
        for k in ["x", "y", "t", "p", "label"]:
            np.testing.assert_array_equal(s["events"][k], f["events"][k], err_msg=k)
        assert s["meta"] == f["meta"]
        assert s["meta"]["hashes"]  # generate's hashes, recomputed from the same bytes
        np.testing.assert_array_equal(snowkey.voxel_grid(s["events"], 480, 640), f["voxel"])
    assert ds[-1]["meta"]["name"] == names[-1][1]
    # ... and the Dataset read them from there instead of simulating its own.
    assert cached() == before
    with pytest.raises(IndexError):
        ds[len(ds)]


def test_other_epoch_differs_but_is_reproducible(small_dataset):
    recipe, out = small_dataset
    e0 = snowkey.Dataset(recipe, "train", cache=out, hashes=False)[0]
    a = snowkey.Dataset(recipe, "train", epoch=3, cache=out, hashes=False)[0]
    b = snowkey.Dataset(recipe, "train", epoch=3, cache=out, hashes=False)[0]
    same(a, b)
    np.testing.assert_array_equal(a["gt_image"], e0["gt_image"])  # same background frame
    assert a["meta"]["frame"] == e0["meta"]["frame"] and a["meta"]["snow"]["clip"] == e0["meta"]["snow"]["clip"]
    assert a["meta"]["epoch"] == 3
    assert a["meta"]["haze"] != e0["meta"]["haze"]
    assert not np.array_equal(a["masked_image"], e0["masked_image"])
    assert len(a["events"]) != len(e0["events"]) or not np.array_equal(a["events"], e0["events"])
    assert e0["meta"]["hashes"] == {}
    # metrics=False: the same arrays, PSNR / SSIM left out of the meta.
    m0 = snowkey.Dataset(recipe, "train", cache=out, hashes=False, metrics=False, prepare=False)[0]
    assert m0["meta"]["metrics"] == {"psnr": None, "ssim": None} and e0["meta"]["metrics"]["ssim"] is not None
    for k in KEYS:
        np.testing.assert_array_equal(m0[k], e0[k], err_msg=k)
    assert {k: v for k, v in m0["meta"].items() if k != "metrics"} == {k: v for k, v in e0["meta"].items() if k != "metrics"}


def test_demo_recipe_sample_count():
    r = snowkey.Recipe(REPO / "recipes" / "demo.toml")
    assert r.splits == {"train": 8, "test": 4}
    for split, n in r.splits.items():
        assert len(snowkey.Dataset(r, split, prepare=False, cache=REPO / "target" / "py-demo-cache")) == n


def _item(args):
    ds, i = args
    s = ds[i]
    return {k: s[k] for k in KEYS} | {"meta": s["meta"]}


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_pickle_and_workers_give_identical_samples(small_dataset, method):
    recipe, out = small_dataset
    ds = snowkey.Dataset(recipe, "train", cache=out, hashes=False)
    want = [_item((ds, i)) for i in range(len(ds))]
    back = pickle.loads(pickle.dumps(ds))
    same(_item((back, 0)), want[0])
    with mp.get_context(method).Pool(2) as pool:
        got = pool.map(_item, [(ds, i) for i in range(len(ds))] * 2)
    for k, g in enumerate(got):
        same(g, want[k % len(ds)])
    # The parent's dataset still works after its workers have gone (a forked copy of its
    # native state is never dropped in the child).
    same(_item((ds, 1)), want[1])


def test_threads_give_identical_samples(small_dataset):
    recipe, out = small_dataset
    ds = snowkey.Dataset(recipe, "train", cache=out, hashes=False)
    want = [ds[i] for i in range(len(ds))]
    with ThreadPoolExecutor(2) as ex:
        got = list(ex.map(ds.__getitem__, list(range(len(ds))) * 2))
    for k, g in enumerate(got):
        same(g, want[k % len(ds)])


def evsnow_loader_reference(out, meta):
    """EVSnow's loader (evsnow/dataset.py + event_utils.load_events_voxelgrid +
    utils.load_img) re-implemented from its description on the files generate wrote: PNGs
    read in B, G, R order as its double BGR -> RGB conversion leaves them, float32 / 255,
    per-image mean / std (population) applied to input and target, voxel .npy with non-zero
    cells normalised, bottom 50 rows zeroed, channels first."""
    seq = out / meta["split"] / meta["sequence"]
    n = meta["name"]
    load = lambda p: np.asarray(Image.open(p).convert("RGB"))[:, :, ::-1].astype(np.float32) / 255.0  # noqa: E731
    img = load(seq / "masked_images" / f"{n}.png")
    gt = load(seq / "gt_images" / f"{n}.png")
    mean, std = img.mean(), img.std()
    img, gt = (img - mean) / std, (gt - mean) / std
    vox = np.float32(np.load(seq / "voxel" / f"events_{n}.npy"))
    idx = np.nonzero(vox)
    if idx[0].size > 0 and vox[idx].std() > 0:
        vox[idx] = (vox[idx] - vox[idx].mean()) / vox[idx].std()
    vox[-50:, :, :] = 0
    x = np.concatenate([img, vox], axis=-1).transpose(2, 0, 1)
    return x, gt.transpose(2, 0, 1), mean, std


def test_evsnow_tensors_follow_the_loader(small_dataset):
    recipe, out = small_dataset
    ds = snowkey.Dataset(recipe, "train", cache=out, hashes=False, prepare=False)
    for i in range(len(ds)):
        s = ds[i]
        x, y, mean, std = snowkey.evsnow_tensors(s, with_stats=True)
        rx, ry, rmean, rstd = evsnow_loader_reference(out, s["meta"])
        assert x.shape == (13, 480, 640) and y.shape == (3, 480, 640)
        assert x.dtype == y.dtype == np.float32 and x.flags["C_CONTIGUOUS"]
        assert mean == rmean and std == rstd
        np.testing.assert_array_equal(x, rx)
        np.testing.assert_array_equal(y, ry)
        assert abs(float(x[:3].mean())) < 1e-4 and abs(float(x[:3].std()) - 1) < 1e-4
        assert not x[3:, -50:].any() and x[3:].any()
    rgb, _ = snowkey.evsnow_tensors(s, channels="rgb")
    np.testing.assert_allclose(rgb[:3], x[2::-1], rtol=0, atol=1e-5)  # sums in another order
    np.testing.assert_array_equal(rgb[3:], x[3:])
    with pytest.raises(ValueError, match="channels"):
        snowkey.evsnow_tensors(s, channels="bgr")


def test_recipe_errors_carry_file_line_col(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text((REPO / "recipes" / "demo.toml").read_text().replace("seed = 7", "seed = -7"))
    with pytest.raises(ValueError) as e:
        snowkey.Recipe(bad)
    cli = run_snowkey("validate", bad, check=False)
    assert cli.returncode != 0
    msg = str(e.value)
    assert msg.startswith(f"{bad}:") and msg in cli.stderr
    with pytest.raises(FileNotFoundError):
        snowkey.Recipe(tmp_path / "none.toml")
    with pytest.raises(ValueError, match="split `val` is not in recipe"):
        snowkey.Dataset(REPO / "recipes" / "demo.toml", "val", prepare=False)
    r = snowkey.Recipe(REPO / "recipes" / "demo.toml")
    assert pickle.loads(pickle.dumps(r)).hash == r.hash


def test_generate_with_progress_equals_the_cli(small_dataset, tmp_path):
    recipe, out = small_dataset
    events = []
    rep = snowkey.generate(recipe, tmp_path / "py", jobs=2, progress=events.append)
    assert rep["generated"] == rep["planned"] == 3 and not rep["failures"]
    kinds = [e["event"] for e in events]
    assert kinds[0] in ("preparing", "started") and kinds.count("sample") == 3
    a = json.loads((out / "manifest.json").read_text())
    b = json.loads(rep["manifest"].read_text() if hasattr(rep["manifest"], "read_text") else open(rep["manifest"]).read())
    assert a["samples"] == b["samples"]


def test_haze_and_snowy_follow_the_formulas():
    rng = np.random.default_rng(0)
    j = rng.random((4, 5, 3))
    d = rng.random((4, 5)).astype(np.float32)
    h = snowkey.haze(j, d, 0.8, 1.2)
    t = np.exp(-1.2 * d.astype(np.float64))[..., None]
    np.testing.assert_allclose(h, j * t + 0.8 * (1 - t), rtol=1e-12)
    c = rng.random((4, 5))
    s = snowkey.snowy(h, c, 0.9, alpha=0.5)
    k = (0.5 * c)[..., None]
    np.testing.assert_allclose(s, (1 - k) * h + k * 0.9, rtol=1e-12)
    with pytest.raises(ValueError, match="alpha"):
        snowkey.snowy(h, c, 0.9, alpha=2.0)
