"""composite / coverage / voxel_grid / haze / snowy / augment against the CLI and the
generated dataset."""
import os
import threading
import time

import numpy as np
import pytest
from PIL import Image

import snowkey
from conftest import run_snowkey


def random_events(n, w, h, t0, t1, seed, dtype=None):
    rng = np.random.default_rng(seed)
    ev = np.zeros(n, dtype=dtype or snowkey.EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(t0, t1, n))
    ev["x"] = rng.integers(0, w, n)
    ev["y"] = rng.integers(0, h, n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


@pytest.fixture(scope="module")
def inputs(tmp_path_factory, dsec_seq):
    d = tmp_path_factory.mktemp("comp")
    bg_path = dsec_seq / "events" / "left" / "events.h5"
    bg, _ = snowkey.read_events(bg_path)
    t0 = int(bg["t"][0])
    snow = random_events(60_000, 640, 480, t0, t0 + 200_000, 1)
    snow_path = d / "snow.npy"
    snowkey.write_events(snow_path, snow, width=640, height=480, layout="npy")
    rng = np.random.default_rng(2)
    lum = rng.integers(0, 256, (480, 640), dtype=np.uint8)
    bright = rng.integers(0, 65536, (480, 640), dtype=np.uint16)
    keep = rng.integers(0, 65536, (480, 640), dtype=np.uint16)
    Image.fromarray(lum).save(d / "lum.png")
    Image.fromarray(bright).save(d / "bright.png")
    Image.fromarray(keep).save(d / "keep.png")
    return dict(dir=d, bg_path=bg_path, bg=bg, snow_path=snow_path, snow=snow, lum=lum, bright=bright, keep=keep, t0=t0)


@pytest.mark.parametrize("opts", [
    {},
    {"alpha": 0.7, "blend": "additive", "polarity": "physical", "refractory_us": 300, "contrast": 0.3,
     "overlap_window_us": 800, "max_occlusion_us": 5000},
    {"thinning": True},
])
def test_composite_equals_the_cli_event_for_event(inputs, opts):
    d = inputs["dir"]
    out = d / f"out{len(opts)}.h5"
    matte = d / f"matte{len(opts)}.png"
    t0 = inputs["t0"]
    exposure = (t0 + 50_000, t0 + 60_000)
    args = ["composite", "--background", inputs["bg_path"], "--snow", inputs["snow_path"],
            "--luminance", d / "lum.png", "--brightness", d / "bright.png", "--out", out,
            "--exposure", f"{exposure[0]}:{exposure[1]}", "--matte", matte]
    kw = {}
    for k in ["alpha", "blend", "polarity", "refractory_us", "contrast", "overlap_window_us", "max_occlusion_us"]:
        if k in opts:
            args += [f"--{k.replace('_', '-')}", opts[k]]
            kw[k] = opts[k]
    if opts.get("thinning"):
        args += ["--keep-probability", d / "keep.png", "--seed", 11, "--sequence", "s", "--sample", "000001"]
        kw.update(keep_probability=inputs["keep"], seed=11, sequence="s", sample="000001")
    run_snowkey(*args)
    ev, counts, m = snowkey.composite(inputs["bg"], inputs["snow"], inputs["lum"], inputs["bright"], exposure=exposure, **kw)
    cli, _ = snowkey.read_events(out)
    assert cli.dtype == snowkey.LABELLED_EVENT_DTYPE
    assert len(ev) == len(cli) == counts["background_kept"] + counts["snow_kept"]
    np.testing.assert_array_equal(ev, cli)
    assert 0 < counts["snow_kept"] and 0 < counts["background_dropped"]
    if opts.get("thinning"):
        assert counts["background_thinned"] > 0
    np.testing.assert_array_equal(m, np.asarray(Image.open(matte)))
    cov = snowkey.coverage(inputs["snow"], 640, 480, *exposure, overlap_window_us=kw.get("overlap_window_us", 500),
                           max_occlusion_us=kw.get("max_occlusion_us", 10_000), as_u16=True)
    np.testing.assert_array_equal(cov, m)
    c = snowkey.coverage(inputs["snow"], 640, 480, *exposure, overlap_window_us=kw.get("overlap_window_us", 500),
                         max_occlusion_us=kw.get("max_occlusion_us", 10_000))
    assert c.dtype == np.float64 and 0 <= c.min() and c.max() <= 1 and c.max() > 0


def test_composite_errors_name_the_argument(inputs):
    with pytest.raises(ValueError, match="alpha"):
        snowkey.composite(inputs["bg"], inputs["snow"], inputs["lum"], 0.5, alpha=1.5)
    with pytest.raises(ValueError, match="blend `x`"):
        snowkey.composite(inputs["bg"], inputs["snow"], inputs["lum"], 0.5, blend="x")
    bad = inputs["snow"].copy()
    bad["t"][10] = 0
    with pytest.raises(ValueError, match="snow stream: event 10 goes back in time"):
        snowkey.composite(inputs["bg"], bad, inputs["lum"], 0.5)
    with pytest.raises(ValueError, match="field `p`"):
        snowkey.composite(inputs["bg"], {"x": [1], "y": [1], "t": [1]}, inputs["lum"], 0.5)


def test_panic_becomes_runtime_error():
    with pytest.raises(RuntimeError, match="internal error in snowkey.*test panic"):
        snowkey._native._panic_for_test()


def test_composite_releases_the_gil(inputs):
    n = 1_000_000
    bg = random_events(n, 640, 480, 0, 1_000_000, 5)
    snow = random_events(n // 3, 640, 480, 0, 1_000_000, 6)
    lum = inputs["lum"]
    call = lambda: snowkey.composite(bg, snow, lum, 0.6)
    call()
    # While a composite runs in another thread, Python code keeps running (it could not if
    # the call held the GIL): the main thread's loop rate stays near its rate next to a
    # thread that sleeps (which releases the GIL); a GIL-holding call would stop it.
    def rate_next_to(target):
        th = threading.Thread(target=target)
        t = time.perf_counter()
        th.start()
        k = 0
        while th.is_alive():
            k += 1
        return k / (time.perf_counter() - t)
    base = rate_next_to(lambda: time.sleep(0.5))
    rate = rate_next_to(call)
    assert rate > 0.25 * base, (rate, base)
    # Two calls in two threads against one after the other (needs two idle cores: the
    # figure is only meaningful on an otherwise idle machine, see docs/performance.md).
    best1 = min(_timed(call) for _ in range(2))
    def two():
        ts = [threading.Thread(target=call) for _ in range(2)]
        [t.start() for t in ts]
        [t.join() for t in ts]
    best2 = min(_timed(two) for _ in range(2))
    if os.getloadavg()[0] < 1.0:
        assert best2 < 1.6 * best1, (best1, best2)


def _timed(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def test_augment_identity_and_flip():
    ev = random_events(1000, 64, 48, 0, 10_000, 3)
    same = snowkey.augment(ev, src_size=(64, 48), dst_size=(64, 48))
    np.testing.assert_array_equal(same, ev)
    fl = snowkey.augment(ev, src_size=(64, 48), dst_size=(64, 48), flip=True)
    np.testing.assert_array_equal(fl["x"], 63 - ev["x"])
    fast = snowkey.augment(ev, src_size=(64, 48), dst_size=(64, 48), speed=2.0, offsets_us=[0, 100])
    assert len(fast) == 2 * len(ev) and np.all(np.diff(fast["t"]) >= 0) and fast["t"].max() <= 5000
    with pytest.raises(ValueError, match="speed"):
        snowkey.augment(ev, src_size=(64, 48), dst_size=(64, 48), speed=0.0)


def test_augment_draws_from_a_recipe_as_generate_does(small_dataset):
    """With a recipe, the draws not given are generate's for the named sequence (its meta
    records them); another seed draws anew inside the recipe's bounds; explicit values win."""
    recipe, out = small_dataset
    s = snowkey.Dataset(recipe, "train", cache=out, hashes=False, prepare=False)[0]
    m = s["meta"]["snow"]["augment"]
    ev = random_events(20_000, 320, 240, 0, 200_000, 4)
    sizes = dict(src_size=(320, 240), dst_size=(640, 480))
    drawn = snowkey.augment(ev, **sizes, recipe=recipe, sequence=s["meta"]["sequence"])
    layers = m["layers"]
    explicit = snowkey.augment(
        ev, **sizes, speed=m["speed"], flip=m["flip"], offsets_us=[0] * len(layers),
        rotation_deg=[np.degrees(layer["jitter"]["rotation_rad"]) for layer in layers],
        scale=[layer["jitter"]["scale"] for layer in layers],
        translate_px=[(layer["jitter"]["tx"], layer["jitter"]["ty"]) for layer in layers])
    np.testing.assert_array_equal(drawn, explicit)
    r = snowkey.Recipe(recipe)
    again = snowkey.augment(ev, **sizes, recipe=r, seed=r.seed, sequence=s["meta"]["sequence"])
    np.testing.assert_array_equal(again, drawn)
    other = [snowkey.augment(ev, **sizes, recipe=r, seed=k, sequence="x") for k in range(3)]
    assert not all(len(o) == len(drawn) and np.array_equal(o, drawn) for o in other)
    for o in other:  # speed in [0.8, 1.5]: the 200 ms of source map into [133, 250] ms
        assert 200_000 / 1.5 - 2 <= o["t"].max() <= 200_000 / 0.8 + 2
    ident = snowkey.augment(ev, src_size=(320, 240), dst_size=(320, 240), recipe=r, sequence="x",
                            speed=1.0, flip=False, density=1, rotation_deg=0.0, scale=1.0,
                            translate_px=(0.0, 0.0))
    np.testing.assert_array_equal(ident, ev)
    with pytest.raises(ValueError, match="recipe"):
        snowkey.augment(ev, **sizes, seed=3)
    with pytest.raises(ValueError, match="offsets_us"):
        snowkey.augment(ev, **sizes, density=2, offsets_us=[0])


def test_haze_matches_the_datasets_haze_images(small_dataset):
    """`haze(gt, depth, A, beta)` of a generated sample against its haze_images PNG. The
    demo's backgrounds are synthetic scenes hazed from the float render before the gt PNG
    is quantised, so the haze of the uint8 gt may differ by one quantisation step (and by
    no more); with the parameters swapped or A / beta changed it does not match."""
    recipe, out = small_dataset
    ds = snowkey.Dataset(recipe, "train", cache=out, hashes=False)
    s = ds[0]
    a, beta = s["meta"]["haze"]["A"], s["meta"]["haze"]["beta"]
    got = snowkey.to_u8(snowkey.haze(s["gt_image"], s["depth"], a, beta)).astype(int)
    want = s["haze_image"].astype(int)
    assert np.abs(got - want).max() <= 1
    assert (got == want).mean() > 0.9
    other = snowkey.to_u8(snowkey.haze(s["gt_image"], s["depth"], min(1.0, a + 0.2), beta + 0.5)).astype(int)
    assert np.abs(other - want).max() > 1
