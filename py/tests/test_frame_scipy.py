"""`snowkey frame`'s image side against numpy and scipy: the hazy image and its luminance
from the spec's formulas, and the snow brightness b = min(1, a_amb A + a_loc G(L_haze)) with
G = scipy.ndimage.gaussian_filter(mode="reflect", radius=ceil(4 sigma)).

The depth map is written here as a minimal uncompressed OpenEXR file (one FLOAT channel
"Z"), so the test does not depend on snowkey's own EXR writer."""
import math
import struct

import numpy as np
import pytest
from PIL import Image
from scipy.ndimage import gaussian_filter

from conftest import run_snowkey

A, BETA, A_AMB, A_LOC = 0.8, 1.1, 0.7, 0.6


def write_exr_z(path, depth):
    """Scanline OpenEXR 2.0, NO_COMPRESSION, one FLOAT channel Z (the file format spec)."""
    h, w = depth.shape

    def attr(name, kind, data):
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(data)) + data

    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = b"".join([
        attr("channels", "chlist", b"Z\0" + struct.pack("<iBBBBii", 2, 0, 0, 0, 0, 1, 1) + b"\0"),
        attr("compression", "compression", b"\0"),
        attr("dataWindow", "box2i", box),
        attr("displayWindow", "box2i", box),
        attr("lineOrder", "lineOrder", b"\0"),
        attr("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
        attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0)),
        attr("screenWindowWidth", "float", struct.pack("<f", 1.0)),
    ]) + b"\0"
    start = 8 + len(header) + 8 * h
    line = 8 + 4 * w
    offsets = struct.pack(f"<{h}Q", *[start + y * line for y in range(h)])
    rows = b"".join(struct.pack("<ii", y, 4 * w) + depth[y].astype("<f4").tobytes() for y in range(h))
    path.write_bytes(struct.pack("<ii", 20000630, 2) + header + offsets + rows)


def grey16(path):
    a = np.asarray(Image.open(path))
    assert a.dtype == np.uint16 or a.dtype == np.int32, a.dtype
    return a.astype(np.int64)


@pytest.mark.parametrize("sigma", [2.3, 6.0])
def test_frame_brightness_is_scipys_reflected_gaussian(tmp_path, sigma):
    rng = np.random.default_rng(4)
    h, w = 37, 50
    yy, xx = np.mgrid[0:h, 0:w]
    # Structure at every scale: a bright blob, an edge and noise.
    base = np.stack([xx / (w - 1), yy / (h - 1), (xx > 30).astype(float)], -1)
    img = np.clip(base * 0.7 + rng.random((h, w, 3)) * 0.3, 0, 1)
    img8 = (img * 255 + 0.5).astype(np.uint8)
    ip = tmp_path / "j.png"
    Image.fromarray(img8).save(ip)
    depth = (rng.random((h, w)) * 0.5 + xx / (2 * w)).astype(np.float32)
    dp = tmp_path / "d.exr"
    write_exr_z(dp, depth)
    out = tmp_path / "out"
    run_snowkey("frame", "--image", ip, "--depth", dp, "--A", A, "--beta", BETA,
                "--a-amb", A_AMB, "--a-loc", A_LOC, "--light-sigma", sigma, "--out", out)

    # Hazy image and luminance (spec §1 and §7), 16-bit luminance.png.
    j = img8.astype(np.float64) / 255.0
    t = np.exp(-BETA * depth.astype(np.float64))[..., None]
    haze = j * t + A * (1 - t)
    lum = 0.299 * haze[..., 0] + 0.587 * haze[..., 1] + 0.114 * haze[..., 2]
    got_l = grey16(out / "luminance.png")
    assert np.abs(got_l - np.floor(lum * 65535 + 0.5)).max() <= 1
    np.testing.assert_array_equal(np.asarray(Image.open(out / "haze.png")).astype(np.int64),
                                  np.floor(haze * 255 + 0.5).astype(np.int64))

    radius = math.ceil(4 * sigma)
    g = gaussian_filter(lum, sigma, mode="reflect", radius=radius)
    want = np.floor(np.minimum(1.0, A_AMB * A + A_LOC * g) * 65535 + 0.5)
    got_b = grey16(out / "brightness.png")
    assert np.abs(got_b - want).max() <= 1, np.abs(got_b - want).max()
    # The check tells border rules apart: scipy's "mirror" (edge sample not repeated) gives
    # other values. (Truncating at round(4 sigma) instead of ceil(4 sigma) moves a value by
    # less than one 16-bit step, so the radius is checked by the Rust tests on f64 values.)
    mirror = gaussian_filter(lum, sigma, mode="mirror", radius=radius)
    assert np.abs(np.floor(np.minimum(1.0, A_AMB * A + A_LOC * mirror) * 65535 + 0.5) - got_b).max() > 1
