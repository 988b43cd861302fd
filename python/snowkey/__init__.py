"""snowkey: event-camera datasets of snow by chroma-key compositing, from Python.

Every step of the toolkit on numpy arrays (read/write events, composite, coverage, haze,
snowy, augment, EVSnow voxel grids), recipes and ``generate``, and :class:`Dataset`, a
map-style dataset that composites snow freshly for every epoch. Events are structured
arrays with fields ``x`` (u16), ``y`` (u16), ``t`` (i64, µs), ``p`` (u8, 0/1) and, where
the compositor produced them, ``label`` (u8: 0 background, 1 snow). See docs/python.md.
"""

from __future__ import annotations

from typing import Any, Callable, Iterator, Mapping, Optional, Sequence, Tuple, Union
import os

import numpy as np

from . import _native
from ._native import DsecSequence, Recipe
from .dataset import Dataset, evsnow_tensors

__version__: str = _native.__version__

EVENT_DTYPE, LABELLED_EVENT_DTYPE = _native.event_dtypes()
"""Dtypes of the event arrays snowkey returns (aligned fields, 16 bytes per event)."""

__all__ = [
    "EVENT_DTYPE",
    "LABELLED_EVENT_DTYPE",
    "Dataset",
    "DsecSequence",
    "Recipe",
    "augment",
    "composite",
    "coverage",
    "evsnow_tensors",
    "generate",
    "haze",
    "iter_events",
    "read_events",
    "snowy",
    "to_u8",
    "voxel_grid",
    "write_events",
]

PathLike = Union[str, "os.PathLike[str]"]
Events = Any  # a structured numpy array (or a mapping with x, y, t, p)

_FIELDS = (("x", np.uint16), ("y", np.uint16), ("t", np.int64), ("p", np.uint8))


def _col(ev: Any, name: str, dtype: Any) -> np.ndarray:
    try:
        a = np.asarray(ev[name])
    except (KeyError, ValueError, IndexError) as e:
        raise ValueError(f"events: no field `{name}` (give a structured array with x, y, t, p)") from e
    if a.ndim != 1:
        raise ValueError(f"events: field `{name}` has shape {a.shape}; expected one dimension")
    if a.dtype != dtype:
        if a.dtype.kind not in "iub":
            raise ValueError(f"events: field `{name}` has dtype {a.dtype}; expected integers ({np.dtype(dtype)})")
        info = np.iinfo(dtype)
        if a.size and (a.min() < info.min or a.max() > info.max):
            raise ValueError(f"events: field `{name}` has values outside {np.dtype(dtype)}")
        a = a.astype(dtype)
    elif not a.flags.aligned:
        a = a.copy()
    return a


def _cols(ev: Any) -> dict:
    """Field views of the events (no copy for snowkey's own arrays)."""
    return {name: _col(ev, name, dt) for name, dt in _FIELDS}


def _plane(a: Any, name: str) -> np.ndarray:
    """A 2-D float64 plane in [0, 1]; uint8 / uint16 images are scaled as PNG readers do."""
    a = np.asarray(a)
    if a.ndim != 2:
        raise ValueError(f"{name}: shape {a.shape}; expected (H, W)")
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    if a.dtype == np.uint16:
        return a.astype(np.float64) / 65535.0
    return np.asarray(a, dtype=np.float64)


def _image(a: Any, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"{name}: shape {a.shape}; expected (H, W, 3)")
    if a.dtype == np.uint8:
        return a.astype(np.float64) / 255.0
    if a.dtype == np.uint16:
        return a.astype(np.float64) / 65535.0
    return np.asarray(a, dtype=np.float64)


def to_u8(image: Any) -> np.ndarray:
    """Quantise a [0, 1] float image to uint8 exactly as snowkey's PNG writer does
    (``floor(clamp(v) * 255 + 0.5)``, NaN -> 0)."""
    v = np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0)
    return np.floor(np.clip(v, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def read_events(
    path: PathLike,
    t0_us: Optional[int] = None,
    t1_us: Optional[int] = None,
    *,
    width: Optional[int] = None,
    height: Optional[int] = None,
) -> Tuple[np.ndarray, Optional[Tuple[int, int]]]:
    """Read the events of ``[t0_us, t1_us)`` (absolute µs; whole file by default) of any
    format the CLI reads: DSEC ``events.h5`` (windows through ``ms_to_idx``), EVT 3.0 /
    2.0 RAW, DAT, CSV, ``.npy`` / ``.npz``, EVSnow ``.h5``. ``width``/``height`` override
    the sensor size (events outside are dropped). Returns ``(events, (width, height))``
    (size None when the file declares none); events carry ``label`` when the file has
    labels (EVSnow, ``snowkey composite`` output)."""
    return _native.read_events(os.fspath(path), t0_us, t1_us, width=width, height=height)


def iter_events(
    path: PathLike,
    window_us: int,
    t0_us: Optional[int] = None,
    t1_us: Optional[int] = None,
    *,
    width: Optional[int] = None,
    height: Optional[int] = None,
) -> Iterator[Tuple[int, np.ndarray]]:
    """Stream a file window by window with bounded memory: yields ``(t0, events)`` for
    each ``[t0, t0 + window_us)`` from ``t0_us`` (default: the first event's time) up to
    the last event (or ``t1_us``); empty windows are yielded too."""
    return _native.EventIter(os.fspath(path), window_us, t0_us, t1_us, width=width, height=height)


def write_events(
    path: PathLike,
    events: Events,
    *,
    width: int,
    height: int,
    layout: Optional[str] = "dsec",
    compression: Union[str, int, None] = None,
) -> None:
    """Write events to ``path``. ``layout``: ``"dsec"`` (events.h5 with ``ms_to_idx``,
    compressed as ``compression`` says: ``"zstd[:LEVEL]"``, ``"lz4[:LEVEL]"``,
    ``"gzip[:LEVEL]"``, ``"none"``, or an int (the zstd level); None: the CLI's default,
    ``zstd:2``), ``"evsnow"`` (per-sample h5), or a CLI format
    name (``evt3``, ``evt2``, ``dat``, ``csv``, ``npy``, ``npz``); None: from the
    extension. A ``label`` field is written where the layout has one (dsec, evsnow)."""
    names = getattr(getattr(events, "dtype", None), "names", None) or ()
    label = None
    if "label" in names or (isinstance(events, Mapping) and "label" in events):
        label = _col(events, "label", np.uint8)
    _native.write_events(os.fspath(path), _cols(events), label, width=width, height=height,
                         layout=layout, compression=compression)


def composite(
    background: Events,
    snow: Events,
    luminance: Any,
    brightness: Union[float, Any],
    *,
    contrast: float = 0.2,
    overlap_window_us: int = 500,
    max_occlusion_us: int = 10_000,
    alpha: float = 1.0,
    blend: str = "over",
    polarity: str = "recorded",
    refractory_us: int = 0,
    keep_probability: Optional[Any] = None,
    seed: int = 0,
    sequence: str = "",
    sample: str = "",
    exposure: Optional[Tuple[int, int]] = None,
) -> Tuple[Any, ...]:
    """Composite snow events into background events (spec/compositing.md §4–§6), with
    every option of ``snowkey composite``; the result equals the CLI's, event for event.

    ``luminance`` (hazy luminance) and ``brightness`` (snow brightness, or one number)
    are (H, W) planes in [0, 1] (uint8/uint16 images are scaled like PNGs);
    ``keep_probability`` turns haze thinning on, seeded by (seed, sequence, sample).
    Returns ``(events, counts)``: labelled events and the counts dict; with ``exposure``
    ``(t0_us, t1_us)`` also the 16-bit coverage matte of that exposure (as ``--matte``)."""
    lum = _plane(luminance, "luminance")
    if np.isscalar(brightness):
        b = float(brightness)  # type: ignore[arg-type]
        if not 0.0 <= b <= 1.0:
            raise ValueError(f"brightness {b}: snow brightness must be in [0, 1]")
        bright = b  # filled in Rust (no plane built here)
    else:
        bright = _plane(brightness, "brightness")
    keep = None if keep_probability is None else _plane(keep_probability, "keep_probability")
    return _native.composite(_cols(background), _cols(snow), lum, bright, contrast,
                             overlap_window_us, max_occlusion_us, alpha, blend, polarity,
                             refractory_us, keep, seed, sequence, sample,
                             None if exposure is None else (int(exposure[0]), int(exposure[1])))


def coverage(
    snow: Events,
    width: int,
    height: int,
    t0_us: int,
    t1_us: int,
    *,
    overlap_window_us: int = 500,
    max_occlusion_us: int = 10_000,
    as_u16: bool = False,
) -> np.ndarray:
    """The coverage matte of exposure ``[t0_us, t1_us]`` from placed snow events: (H, W)
    float64 in [0, 1], or with ``as_u16`` the 16-bit matte ``snowkey composite --matte``
    writes."""
    return _native.coverage(_cols(snow), width, height, t0_us, t1_us, overlap_window_us,
                            max_occlusion_us, as_u16)


def voxel_grid(events: Events, height: int, width: int, bins: int = 10, rule: str = "evsnow") -> np.ndarray:
    """EVSnow's voxel grid exactly as the dataset writes it (``voxel/events_*.npy``):
    (H, W, 10) float32; the first 10 ms of the events, each adding its polarity (-1/+1),
    unweighted, to bins floor(t_norm) and floor(t_norm) + 1; zeros when the kept
    polarities sum to 0."""
    if rule != "evsnow":
        raise ValueError(f"rule `{rule}`: only `evsnow` is implemented")
    if bins != 10:
        raise ValueError(f"bins = {bins}: EVSnow's rule uses 10 bins")
    return _native.voxel_grid(_cols(events), height, width)


def haze(image: Any, depth: Any, A: float, beta: float) -> np.ndarray:
    """Haze (Koschmieder): ``I = J t + A (1 - t)`` with ``t = exp(-beta d)``; ``image``
    (H, W, 3) in [0, 1] (or uint8), ``depth`` the normalised depth ``d`` (H, W).
    Returns (H, W, 3) float64."""
    return _native.haze(_image(image, "image"), np.asarray(depth, dtype=np.float32), A, beta)


def snowy(hazy: Any, matte: Any, brightness: Union[float, Any], alpha: float = 0.9, blend: str = "over") -> np.ndarray:
    """The snowy image: ``(1 - alpha c) I + alpha c b`` (over) or ``clip(I + alpha c b)``
    (additive), from the hazy image, the coverage ``c`` (H, W) and the snow brightness
    ``b`` (H, W or one number). Returns (H, W, 3) float64."""
    img = _image(hazy, "hazy")
    c = _plane(matte, "matte")
    b = np.full(c.shape, float(brightness)) if np.isscalar(brightness) else _plane(brightness, "brightness")  # type: ignore[arg-type]
    return _native.snowy(img, c, b, alpha, blend)


def augment(
    snow: Events,
    *,
    src_size: Tuple[int, int],
    dst_size: Tuple[int, int],
    speed: Optional[float] = None,
    flip: Optional[bool] = None,
    density: Optional[int] = None,
    offsets_us: Optional[Sequence[int]] = None,
    rotation_deg: Optional[Union[float, Sequence[float]]] = None,
    scale: Optional[Union[float, Sequence[float]]] = None,
    translate_px: Optional[Union[Tuple[float, float], Sequence[Tuple[float, float]]]] = None,
    t_seq_us: int = 0,
    recipe: Optional[Union[Recipe, PathLike]] = None,
    seed: Optional[int] = None,
    sequence: str = "",
) -> np.ndarray:
    """Augment snow events (spec/compositing.md §3): time map ``(t - o_i) / speed +
    t_seq_us``, horizontal flip, and per density layer
    ``i`` the placement from ``src_size`` onto ``dst_size`` with its jitter (rotation,
    scale, translation); layers merged in time order.

    Without ``recipe`` every draw not given is the identity (speed 1, no flip, one layer
    per entry of ``offsets_us``, default one layer at offset 0). With ``recipe``, what is
    not given is drawn from the recipe's ``[augment]`` bounds as ``generate`` draws it for
    a sequence named ``sequence``: with ``seed=None`` (the recipe's seed) exactly the
    sequence's draws, another ``seed`` a fresh draw within the bounds. ``density`` layers
    (given or drawn); ``offsets_us`` one per layer (default: 0 for every layer; give
    distinct offsets into a long clip to decorrelate the layers). Jitter values are one
    for all layers or one per layer."""
    drawn: Optional[dict] = None
    if recipe is not None:
        r = recipe if isinstance(recipe, Recipe) else Recipe(os.fspath(recipe))
        s = r.seed if seed is None else int(seed)
        if s < 0:
            raise ValueError(f"seed = {s}: must be >= 0")
        drawn = _native.draw_augment(r, s, sequence)
    elif seed is not None:
        raise ValueError("seed: draws need a recipe (recipe=...) for their bounds")
    if density is None:
        density = len(offsets_us) if offsets_us is not None else (drawn["density"] if drawn else 1)
    k = int(density)
    if k < 1:
        raise ValueError(f"density = {k}: give at least one layer")
    if offsets_us is None:
        offsets_us = [0] * k
    if len(offsets_us) != k:
        raise ValueError(f"offsets_us: {len(offsets_us)} values for {k} layers")
    if speed is None:
        speed = drawn["speed"] if drawn else 1.0
    if flip is None:
        flip = drawn["flip"] if drawn else False

    def jitter(i: int) -> list:
        j = drawn["jitter"] if drawn else []
        return list(j[i]) if i < len(j) else [0.0, 1.0, 0.0, 0.0]

    def per_layer(v: Any, name: str, col: int, pair: bool = False) -> list:
        if v is None:
            return [jitter(i)[col:col + 2] if pair else jitter(i)[col] for i in range(k)]
        is_one = (not pair and np.isscalar(v)) or (pair and len(v) == 2 and np.isscalar(v[0]))
        vals = [v] * k if is_one else list(v)
        if len(vals) != k:
            raise ValueError(f"{name}: {len(vals)} values for {k} layers")
        return vals

    rot = per_layer(rotation_deg, "rotation_deg", 0)
    sc = per_layer(scale, "scale", 1)
    tr = per_layer(translate_px, "translate_px", 2, pair=True)
    layers = [(int(o), float(r_), float(s_), float(t[0]), float(t[1])) for o, r_, s_, t in zip(offsets_us, rot, sc, tr)]
    return _native.augment(_cols(snow), tuple(src_size), tuple(dst_size), float(speed), bool(flip), layers, t_seq_us)


def generate(
    recipe: Union[Recipe, PathLike],
    out: PathLike,
    *,
    jobs: int = 1,
    shard: Optional[Tuple[int, int]] = None,
    resume: bool = False,
    force: bool = False,
    no_stats: bool = False,
    progress: Optional[Callable[[dict], Any]] = None,
) -> dict:
    """Generate the recipe's dataset into ``out`` as ``snowkey generate`` does (same files,
    byte for byte). ``shard=(index, count)``; ``progress`` is called with a dict per event
    (``{"event": "started", "total", "done"}``, ``"preparing"``, ``"sample"`` with split,
    sequence, name, error, ``"finishing"``, ``"warning"`` with ``what``: e.g. a forced
    lighting mode that contradicts ``auto``), from worker threads. Returns the report."""
    r = recipe if isinstance(recipe, Recipe) else Recipe(os.fspath(recipe))
    return _native.generate(r, os.fspath(out), jobs, shard, resume, force, no_stats, progress)
