"""snowkey stats on a dataset written by Python (PIL + h5py): the occluded-pixel histogram
and event counts equal what numpy recomputes from the files, and report.html is
self-contained with every image a valid embedded PNG."""
import base64
import html.parser
import io
import json

import h5py
import numpy as np
import pytest
from PIL import Image

from conftest import run_snowkey

W, H = 80, 90
BINS = 50


def write_sample(root, split, seq, name, rng, frac):
    base = root / split / seq
    for sub in ["masked_images", "gt_images", "mask", "events", "meta"]:
        (base / sub).mkdir(parents=True, exist_ok=True)
    gt = rng.integers(0, 255, size=(H, W, 3), dtype=np.uint8)
    mask = (rng.random((H, W)) < frac).astype(np.uint8) * 255
    snowy = gt.copy()
    snowy[mask > 0] = 250
    Image.fromarray(snowy).save(base / "masked_images" / f"{name}.png")
    Image.fromarray(gt).save(base / "gt_images" / f"{name}.png")
    Image.fromarray(mask).save(base / "mask" / f"{name}.png")
    n = int(rng.integers(50, 500))
    t = np.sort(rng.integers(1_000_000, 1_010_000, size=n)).astype(np.int64)
    label = (rng.random(n) < 0.3).astype(np.uint8)
    with h5py.File(base / "events" / f"events_{name}.h5", "w") as f:
        f["x"] = rng.integers(0, W, size=n).astype(np.uint16)
        f["y"] = rng.integers(0, H, size=n).astype(np.uint16)
        f["t"] = t
        f["p"] = rng.integers(0, 2, size=n).astype(np.uint8)
        f["label"] = label
    meta = {"split": split, "sequence": seq, "name": name,
            "window": {"t0": 1_000_000, "t1": 1_010_000},
            "haze": {"A": float(rng.random()), "beta": float(rng.random())},
            "snow": {"speed": 1.5, "density": 2}, "lighting": "night" if frac > 0.3 else "day",
            "counts": {"background_kept": int((label == 0).sum()), "background_dropped": 3,
                       "snow_kept": int(label.sum()), "snow_dropped": 4}}
    (base / "meta" / f"{name}.json").write_text(json.dumps(meta))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    rng = np.random.default_rng(3)
    fracs = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 0.99, 1.0]
    for i, frac in enumerate(fracs):
        split = "train" if i % 3 else "test"
        write_sample(root, split, f"seq_{i % 4}", f"{i:06d}", rng, frac)
    out = root.parent / (root.name + "_stats")
    run_snowkey("stats", root, "--out", out)
    return root, out


def recompute(root):
    per = {}
    for m in sorted(root.glob("*/*/mask/*.png")):
        a = np.asarray(Image.open(m))
        occ = int((a > 127).sum())
        split, seq = m.parts[-4], m.parts[-3]
        per[(split, seq, m.stem)] = (occ, a.size)
    return per


def test_histogram_equals_numpy_recomputation(report):
    root, out = report
    stats = json.loads((out / "stats.json").read_text())
    per = recompute(root)
    assert len(stats["samples"]) == len(per)
    for s in stats["samples"]:
        occ, n = per[(s["split"], s["sequence"], s["name"])]
        assert s["occluded_pixels"] == occ
        assert abs(s["occluded_pct"] - 100.0 * occ / n) < 1e-12
    for scope in ["overall", "train", "test"]:
        hist = np.zeros(BINS, dtype=int)
        for (split, _, _), (occ, n) in per.items():
            if scope in ("overall", split):
                hist[min(BINS - 1, occ * BINS // n)] += 1
        got = stats["overall"] if scope == "overall" else stats["splits"][scope]
        assert got["occluded_histogram"] == hist.tolist(), scope
    # The histogram spreads over several bins (the test could fail).
    assert sum(1 for c in stats["overall"]["occluded_histogram"] if c) >= 6
    # histogram.csv carries the same counts.
    rows = [l.split(",") for l in (out / "histogram.csv").read_text().splitlines()[1:]]
    overall = [int(r[4]) for r in rows if r[0] == "overall"]
    assert overall == stats["overall"]["occluded_histogram"]


def test_event_counts_equal_the_labels(report):
    root, out = report
    stats = json.loads((out / "stats.json").read_text())
    for s in stats["samples"]:
        with h5py.File(root / s["split"] / s["sequence"] / "events" / f"events_{s['name']}.h5") as f:
            label = f["label"][:]
        assert s["snow_kept"] == int(label.sum())
        assert s["background_kept"] == int((label == 0).sum())
        assert s["background_dropped"] == 3 and s["snow_pruned"] == 4
        assert abs(s["event_rate_hz"] - len(label) / 0.01) < 1e-6


class Refs(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs, self.hrefs, self.tags = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k == "src":
                self.srcs.append(v)
            if k == "href":
                self.hrefs.append(v)


def test_html_report_is_self_contained(report):
    _, out = report
    text = (out / "report.html").read_text()
    p = Refs()
    p.feed(text)
    assert not p.hrefs
    assert "script" not in p.tags and "link" not in p.tags
    assert len(p.srcs) == 8  # 7 plots + the contact sheet
    for src in p.srcs:
        prefix = "data:image/png;base64,"
        assert src.startswith(prefix)
        img = Image.open(io.BytesIO(base64.b64decode(src[len(prefix):], validate=True)))
        img.verify()
        img = Image.open(io.BytesIO(base64.b64decode(src[len(prefix):])))
        assert img.format == "PNG" and img.size[0] > 50 and img.size[1] > 50
        # Not a blank image: the plot or sheet has content.
        # (Colours packed into one integer: np.unique(axis=0) on rows is far slower.)
        rgb = np.asarray(img.convert("RGB")).reshape(-1, 3).astype(np.uint32)
        assert len(np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2])) > 3
    md = (out / "report.md").read_text()
    for f in ["plots/occluded_histogram.png", "contact_sheet.png"]:
        assert f in md and (out / f).is_file()


def test_bad_dataset_is_a_clear_error(tmp_path):
    (tmp_path / "train" / "seq" / "frames").mkdir(parents=True)
    r = run_snowkey("stats", tmp_path, check=False)
    assert r.returncode != 0
    assert "neither" in r.stderr and "seq" in r.stderr
    assert not (tmp_path / "stats").exists()
