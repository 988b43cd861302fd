"""`snowkey.Dataset`: a map-style dataset that composites sample ``i`` on demand, and
`evsnow_tensors`, EVSnow's network input and target built from a sample."""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

from . import _native

PathLike = Union[str, "os.PathLike[str]"]


def _default_cache(recipe: "_native.Recipe") -> str:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "snowkey", f"{recipe.name}-{recipe.hash[:12]}")


class Dataset:
    """Split ``split`` of a recipe as a map-style dataset (``torch.utils.data.Dataset``'s
    protocol, numpy outputs). ``ds[i]`` composites sample ``i`` (``generate``'s order)
    and returns a dict: ``masked_image``, ``gt_image``, ``haze_image`` (H x W x 3 uint8),
    ``mask`` (H x W uint8), ``depth`` (H x W float32), ``events`` (structured, with
    ``label``), ``voxel`` (H x W x 10 float32, EVSnow layout) and ``meta`` (the dict of
    ``meta/<name>.json``).

    With ``epoch=0`` every array and the meta equal what ``snowkey generate`` writes for
    that sample; another epoch redraws augmentation, placement, haze and lighting from
    (recipe seed, epoch, sequence) for the same backgrounds, frames and snow clips.

    ``cache``: the folder in the role of ``generate --out`` for synthetic scenes and the
    ONNX depth cache (default ``$XDG_CACHE_HOME/snowkey/<name>-<hash>``); pass a dataset
    folder ``generate`` wrote to reuse its scenes. Synthetic scenes, simulated snow clips
    and depth maps are kept in the shared cache ``<cache>/.snowkey/cache`` (or the recipe's
    ``[background.synthetic] cache``), the one ``generate`` uses (docs/cluster.md): made
    once, then shared by later datasets, workers, processes and ``generate`` runs. ``hashes``: fill ``meta["hashes"]`` as generate does (encodes the files in
    a temporary folder; ``False`` is faster and leaves it empty). ``metrics``: compute
    ``meta["metrics"]`` (PSNR and SSIM of the snowy image, as generate writes them);
    ``False`` saves ~15 % of a sample and leaves both ``None``. ``threads``: Rust threads per process. ``prepare``: generate the split's
    synthetic scenes now (else on first use of each). Picklable; safe in forked and
    spawned workers (the native state is rebuilt in a new process).
    """

    def __init__(
        self,
        recipe: Union["_native.Recipe", PathLike],
        split: str,
        *,
        epoch: int = 0,
        cache: Optional[PathLike] = None,
        hashes: bool = True,
        metrics: bool = True,
        threads: int = 1,
        prepare: bool = True,
    ) -> None:
        self.recipe = recipe if isinstance(recipe, _native.Recipe) else _native.Recipe(os.fspath(recipe))
        self.split = split
        if epoch < 0:
            raise ValueError(f"epoch = {epoch}: must be >= 0")
        self.epoch = int(epoch)
        self.cache = os.fspath(cache) if cache is not None else _default_cache(self.recipe)
        self.hashes = bool(hashes)
        self.metrics = bool(metrics)
        self.threads = int(threads)
        self._native: Optional[_native.NativeDataset] = None
        self._pid: Optional[int] = None
        self._len = len(self._get_native(prepare))

    def _get_native(self, prepare: bool = False) -> "_native.NativeDataset":
        if self._native is None or self._pid != os.getpid():
            os.makedirs(self.cache, exist_ok=True)
            self._native = _native.NativeDataset(self.recipe, self.split, self.cache,
                                                 threads=self.threads, prepare=prepare)
            self._pid = os.getpid()
        return self._native

    def set_epoch(self, epoch: int) -> None:
        """Draw another epoch from now on (e.g. at the start of each training epoch)."""
        if epoch < 0:
            raise ValueError(f"epoch = {epoch}: must be >= 0")
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self._len

    def names(self) -> List[Tuple[str, str]]:
        """(sequence, sample name) of every index."""
        return list(self._get_native().names())

    def __getitem__(self, index: int) -> Dict[str, Any]:
        if not isinstance(index, (int, np.integer)):
            raise TypeError(f"Dataset indices are integers, not {type(index).__name__}")
        i = int(index)
        n = self._len
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"index {index} is out of range: split `{self.split}` has {n} samples")
        d = self._get_native().get(i, self.epoch, self.hashes, self.metrics)
        d["meta"] = json.loads(d["meta"])
        if self.epoch != 0:
            d["meta"]["epoch"] = self.epoch
        return d

    def __getstate__(self) -> Dict[str, Any]:
        return {
            "recipe": os.fspath(self.recipe.path),
            "split": self.split,
            "epoch": self.epoch,
            "cache": self.cache,
            "hashes": self.hashes,
            "metrics": self.metrics,
            "threads": self.threads,
            "len": self._len,
        }

    def __setstate__(self, s: Dict[str, Any]) -> None:
        self.recipe = _native.Recipe(s["recipe"])
        self.split = s["split"]
        self.epoch = s["epoch"]
        self.cache = s["cache"]
        self.hashes = s["hashes"]
        self.metrics = s["metrics"]
        self.threads = s["threads"]
        self._len = s["len"]
        self._native = None
        self._pid = None

    def __repr__(self) -> str:
        return f"Dataset({os.fspath(self.recipe.path)!r}, {self.split!r}, epoch={self.epoch}, len={self._len})"


#: Rows at the bottom of the voxel grid EVSnow's loader zeroes (the car's hood).
VOXEL_ZERO_BOTTOM_ROWS = 50


def _loader_image(img: Any, channels: str) -> np.ndarray:
    """An 8-bit RGB image as EVSnow's ``load_img(path, isgray=False)`` returns it: float32
    in [0, 1]; ``channels="loader"`` keeps its channel order (it converts BGR to RGB twice,
    once in ``load_img`` and once in ``process_img``, so the planes come out B, G, R)."""
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ValueError(f"image: shape {a.shape}; expected (H, W, 3)")
    if channels == "loader":
        a = a[:, :, ::-1]
    elif channels != "rgb":
        raise ValueError(f'channels = {channels!r}: expected "loader" or "rgb"')
    return np.clip(a.astype(np.float32) / np.float32(255.0), 0, 1)


def evsnow_tensors(
    sample: Dict[str, Any], *, channels: str = "loader", with_stats: bool = False
) -> Union[Tuple[np.ndarray, np.ndarray], Tuple[np.ndarray, np.ndarray, np.float32, np.float32]]:
    """EVSnow's network input and target as its loader (``evsnow/dataset.py``,
    ``DatasetTrain`` / ``DSECTest`` before the training crop and rotations) builds them:

    - the masked image as float32 in [0, 1], normalised by its own mean and std (one of
      each over all pixels and channels, numpy's population std);
    - the voxel grid (float32) with its non-zero cells normalised to zero mean and unit
      std (when that std is > 0), then the bottom 50 rows zeroed;
    - input = image and voxel concatenated on the channel axis, 13 x H x W float32;
    - target = the ground truth normalised with the **input's** mean and std, 3 x H x W.

    ``channels="loader"`` gives the image planes in the loader's order (B, G, R, from its
    double BGR -> RGB conversion); ``"rgb"`` in R, G, B. ``with_stats`` also returns the
    mean and std (as the loader does). One deviation: a constant image (std 0) is divided
    by 1 instead of 0. ``sample`` is a :class:`Dataset` item or any dict with
    ``masked_image``, ``gt_image`` and ``voxel``."""
    img = _loader_image(sample["masked_image"], channels)
    gt = _loader_image(sample["gt_image"], channels)
    mean, std = img.mean(), img.std()
    div = std if std > 0 else np.float32(1.0)
    img = (img - mean) / div
    gt = (gt - mean) / div
    vox = np.array(sample["voxel"], dtype=np.float32, copy=True)
    if vox.ndim != 3 or vox.shape[:2] != img.shape[:2]:
        raise ValueError(f"voxel: shape {vox.shape}; expected ({img.shape[0]}, {img.shape[1]}, bins)")
    nz = np.nonzero(vox)
    if nz[0].size > 0:
        vals = vox[nz]
        m, s = vals.mean(), vals.std()
        if s > 0:
            vox[nz] = (vals - m) / s
    vox[-VOXEL_ZERO_BOTTOM_ROWS:, :, :] = 0.0
    x = np.concatenate([img, vox], axis=-1).transpose(2, 0, 1)
    y = gt.transpose(2, 0, 1)
    x, y = np.ascontiguousarray(x, dtype=np.float32), np.ascontiguousarray(y, dtype=np.float32)
    if with_stats:
        return x, y, np.float32(mean), np.float32(std)
    return x, y
