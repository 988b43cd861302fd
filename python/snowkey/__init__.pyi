"""Type stubs of the snowkey package (docstrings in python/snowkey/__init__.py)."""
import os
from typing import Any, Callable, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from ._native import DsecSequence as DsecSequence, Recipe as Recipe
from .dataset import Dataset as Dataset, evsnow_tensors as evsnow_tensors

PathLike = Union[str, "os.PathLike[str]"]
Events = Union[np.ndarray, Mapping[str, npt.ArrayLike]]

__version__: str
EVENT_DTYPE: np.dtype
LABELLED_EVENT_DTYPE: np.dtype

def to_u8(image: npt.ArrayLike) -> npt.NDArray[np.uint8]: ...
def read_events(
    path: PathLike, t0_us: Optional[int] = None, t1_us: Optional[int] = None, *,
    width: Optional[int] = None, height: Optional[int] = None,
) -> Tuple[np.ndarray, Optional[Tuple[int, int]]]: ...
def iter_events(
    path: PathLike, window_us: int, t0_us: Optional[int] = None, t1_us: Optional[int] = None, *,
    width: Optional[int] = None, height: Optional[int] = None,
) -> Iterator[Tuple[int, np.ndarray]]: ...
def write_events(
    path: PathLike, events: Events, *, width: int, height: int,
    layout: Optional[str] = "dsec", compression: Union[str, int, None] = None,
) -> None: ...
def composite(
    background: Events, snow: Events, luminance: npt.ArrayLike, brightness: Union[float, npt.ArrayLike], *,
    contrast: float = 0.2, overlap_window_us: int = 500, max_occlusion_us: int = 10000,
    alpha: float = 1.0, blend: str = "over", polarity: str = "recorded", refractory_us: int = 0,
    keep_probability: Optional[npt.ArrayLike] = None, seed: int = 0, sequence: str = "", sample: str = "",
    exposure: Optional[Tuple[int, int]] = None,
) -> Tuple[Any, ...]: ...
def coverage(
    snow: Events, width: int, height: int, t0_us: int, t1_us: int, *,
    overlap_window_us: int = 500, max_occlusion_us: int = 10000, as_u16: bool = False,
) -> np.ndarray: ...
def voxel_grid(events: Events, height: int, width: int, bins: int = 10, rule: str = "evsnow") -> npt.NDArray[np.float32]: ...
def haze(image: npt.ArrayLike, depth: npt.ArrayLike, A: float, beta: float) -> npt.NDArray[np.float64]: ...
def snowy(hazy: npt.ArrayLike, matte: npt.ArrayLike, brightness: Union[float, npt.ArrayLike],
          alpha: float = 0.9, blend: str = "over") -> npt.NDArray[np.float64]: ...
def augment(
    snow: Events, *, src_size: Tuple[int, int], dst_size: Tuple[int, int], speed: Optional[float] = None,
    flip: Optional[bool] = None, density: Optional[int] = None, offsets_us: Optional[Sequence[int]] = None,
    rotation_deg: Optional[Union[float, Sequence[float]]] = None,
    scale: Optional[Union[float, Sequence[float]]] = None,
    translate_px: Optional[Union[Tuple[float, float], Sequence[Tuple[float, float]]]] = None, t_seq_us: int = 0,
    recipe: Optional[Union[Recipe, PathLike]] = None, seed: Optional[int] = None, sequence: str = "",
) -> np.ndarray: ...
def generate(
    recipe: Union[Recipe, PathLike], out: PathLike, *, jobs: int = 1, shard: Optional[Tuple[int, int]] = None,
    resume: bool = False, force: bool = False, no_stats: bool = False,
    progress: Optional[Callable[[Dict[str, Any]], Any]] = None,
) -> Dict[str, Any]: ...
