"""`snowkey frame --model` against Python onnxruntime on the same image.

The test re-implements the documented preprocessing (bilinear resize with half-pixel
centres, DPT normalisation (v - 0.5) / 0.5), runs the same tiny ONNX model through Python
onnxruntime, resizes the output back, applies the relative-depth rule d = 1 - n and the haze
formula, and compares with snowkey's 16-bit luminance.png and 8-bit haze.png.
"""
import subprocess
import sys

import numpy as np
import onnxruntime as ort
from PIL import Image

from conftest import REPO, run_snowkey

A, BETA = 0.8, 1.2


def tiny_model(tmp_path):
    model = REPO / "models" / "tiny_dpt.onnx"
    if model.is_file():
        return model
    model = tmp_path / "tiny_dpt.onnx"
    subprocess.run([sys.executable, str(REPO / "py" / "make_tiny_dpt.py"), "--out", str(model)], check=True)
    return model


def coords(d, s):
    x = np.clip((np.arange(d) + 0.5) * s / d - 0.5, 0.0, s - 1)
    x0 = np.floor(x).astype(int)
    return x0, np.minimum(x0 + 1, s - 1), x - x0


def resize(plane, dw, dh):
    """Bilinear, half-pixel centres, edges clamped; f64 arithmetic, f32 result."""
    sh, sw = plane.shape
    p = plane.astype(np.float32).astype(np.float64)
    x0, x1, fx = coords(dw, sw)
    y0, y1, fy = coords(dh, sh)
    top = p[y0][:, x0] * (1 - fx) + p[y0][:, x1] * fx
    bot = p[y1][:, x0] * (1 - fx) + p[y1][:, x1] * fx
    return (top * (1 - fy)[:, None] + bot * fy[:, None]).astype(np.float32)


def test_frame_model_matches_python_onnxruntime(tmp_path):
    h, w = 480, 640
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([(xx * 255 // (w - 1)), (yy * 255 // (h - 1)), ((xx + yy) * 7) % 256], -1).astype(np.uint8)
    ip = tmp_path / "j.png"
    Image.fromarray(img).save(ip)
    model = tiny_model(tmp_path)
    out = tmp_path / "out"
    run_snowkey("frame", "--image", ip, "--model", model, "--preset", "dpt", "--A", A, "--beta", BETA, "--out", out)

    j = img.astype(np.float64) / 255.0
    x = np.stack([(resize(j[..., c], 384, 384) - np.float32(0.5)) / np.float32(0.5) for c in range(3)])
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(model), so, providers=["CPUExecutionProvider"])
    y = sess.run(None, {sess.get_inputs()[0].name: x[None].astype(np.float32)})[0]
    assert y.shape == (1, 384, 384)
    inv = resize(y[0], w, h).astype(np.float64)
    n = (inv - inv.min()) / (inv.max() - inv.min())
    d = (1.0 - n).astype(np.float32).astype(np.float64)
    t = np.exp(-BETA * d)[..., None]
    haze = j * t + A * (1 - t)
    lum = haze @ np.array([0.299, 0.587, 0.114])

    got_lum = np.asarray(Image.open(out / "luminance.png")).astype(np.float64) / 65535.0
    assert got_lum.shape == (h, w)
    assert np.abs(got_lum - lum).max() <= 1.5 / 65535.0
    got_haze = np.asarray(Image.open(out / "haze.png")).astype(int)
    want_haze = np.floor(np.clip(haze, 0, 1) * 255 + 0.5).astype(int)
    assert np.abs(got_haze - want_haze).max() <= 1
    assert (got_haze != want_haze).mean() < 1e-3
    # The depth really varies: haze is not uniform over the frame.
    assert d.std() > 0.05
