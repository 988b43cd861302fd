"""snowkey eval agrees with EVSnow's formulas (scipy) and with scikit-image to 1e-4.

The dataset and the predictions are written here with PIL, so this also checks that eval
reads a dataset made by another tool.
"""
import json

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import gaussian_filter
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from conftest import run_snowkey


def evsnow_psnr(pred, gt):
    pred = pred[:-70].astype(np.float64)
    gt = gt[:-70].astype(np.float64)
    mse = np.mean((pred - gt) ** 2)
    return 20 * np.log10(gt.max() / np.sqrt(mse))


def evsnow_ssim(pred, gt):
    img1 = pred[:-70].astype(np.float64)
    img2 = gt[:-70].astype(np.float64)
    c1 = (0.01 * 255) ** 2
    c2 = (0.03 * 255) ** 2
    mu1 = gaussian_filter(img1, 1.5)
    mu2 = gaussian_filter(img2, 1.5)
    s11 = gaussian_filter(img1 * img1, 1.5) - mu1 ** 2
    s22 = gaussian_filter(img2 * img2, 1.5) - mu2 ** 2
    s12 = gaussian_filter(img1 * img2, 1.5) - mu1 * mu2
    m = ((2 * mu1 * mu2 + c1) * (2 * s12 + c2)) / ((mu1 ** 2 + mu2 ** 2 + c1) * (s11 + s22 + c2))
    return m.mean()


def common_psnr(pred, gt):
    return peak_signal_noise_ratio(gt, pred, data_range=255)


def common_ssim(pred, gt):
    return structural_similarity(gt, pred, gaussian_weights=True, sigma=1.5,
                                 use_sample_covariance=False, channel_axis=-1, data_range=255)


def make_pair(rng, h, w, k):
    yy, xx = np.mgrid[0:h, 0:w]
    gt = np.stack([(xx * (2 + k) + yy) % 200 + 20, (yy * 3 + k * 11) % 230, (xx + yy * (k + 1)) % 180 + 40], -1)
    gt = (gt + rng.integers(0, 30, size=gt.shape)).clip(0, 255).astype(np.uint8)
    noise = rng.normal(0, 4 + 6 * k, size=gt.shape)
    pred = (gt.astype(np.float64) + noise)
    pred[h // 3: h // 3 + 20, w // 4: w // 4 + 30] += 60  # a bright blob
    return pred.clip(0, 255).astype(np.uint8), gt


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    pred_root = tmp_path_factory.mktemp("pred")
    rng = np.random.default_rng(7)
    pairs = {}
    sizes = [(480, 640), (120, 160), (97, 131)]
    for k, (h, w) in enumerate(sizes):
        split = "test" if k == 0 else "train"
        seq = f"seq_{k}"
        pred, gt = make_pair(rng, h, w, k)
        for sub, img in [("masked_images", pred), ("gt_images", gt)]:
            d = root / split / seq / sub
            d.mkdir(parents=True)
            Image.fromarray(img).save(d / "000000.png")
        d = pred_root / split / seq
        d.mkdir(parents=True)
        Image.fromarray(pred).save(d / "000000.png")
        pairs[(split, seq, "000000")] = (pred, gt)
    return root, pred_root, pairs


@pytest.mark.parametrize("conv", ["evsnow", "common"])
def test_eval_matches_python_reference(dataset, conv):
    root, pred_root, pairs = dataset
    out = run_snowkey("eval", "--pred", pred_root, "--dataset", root, "--json", "--conventions", conv)
    report = json.loads(out.stdout)
    assert report["conventions"] == conv
    assert len(report["samples"]) == len(pairs)
    psnr_f, ssim_f = (evsnow_psnr, evsnow_ssim) if conv == "evsnow" else (common_psnr, common_ssim)
    ps, ss = [], []
    for s in report["samples"]:
        pred, gt = pairs[(s["split"], s["sequence"], s["name"])]
        p, q = psnr_f(pred, gt), ssim_f(pred, gt)
        assert abs(s["psnr"] - p) < 1e-4, (s, p)
        assert abs(s["ssim"] - q) < 1e-4, (s, q)
        ps.append(p)
        ss.append(q)
    assert abs(report["psnr"] - np.mean(ps)) < 1e-4
    assert abs(report["ssim"] - np.mean(ss)) < 1e-4


def test_conventions_really_differ(dataset):
    """Guard against a test that cannot fail: the two conventions give different SSIM."""
    _, _, pairs = dataset
    pred, gt = next(iter(pairs.values()))
    assert abs(evsnow_ssim(pred, gt) - common_ssim(pred, gt)) > 1e-3
