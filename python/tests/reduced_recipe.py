"""recipes/demo.toml reduced for tests and benchmarks (same keys, smaller numbers): the one
place that rewrites it, shared by python/tests/conftest.py and scripts/python_bench.py."""
import pathlib
import re
from typing import Optional

REPO = pathlib.Path(__file__).resolve().parents[2]


def reduced_recipe_text(
    *,
    train_sequences: int = 1,
    test_sequences: int = 1,
    train_frames: int = 2,
    test_frames: int = 1,
    scene_frames: int = 3,
    clip_ms: int = 300,
    snow_size: Optional[tuple] = None,
    snowfall_mm_h: Optional[str] = None,
    scene_fps: Optional[float] = None,
    scene_cache: Optional[str] = None,
) -> str:
    """The demo recipe with `train_sequences` x `train_frames` train samples and
    `test_sequences` x `test_frames` test samples, one scene and one snow clip per split,
    scenes of `scene_frames` frames, clips of `clip_ms`; optionally a smaller simulated
    snow sensor (`snow_size` = (width, height)), another snowfall rate distribution,
    another scene frame rate (`scene_fps`: shorter scenes, cheaper to render) and a scene
    cache folder (`scene_cache`, relative to the recipe's folder: generate runs into other
    output folders then reuse the scenes).
    Raises ValueError when the demo recipe no longer has a key it rewrites."""
    t = (REPO / "recipes" / "demo.toml").read_text()
    subs = [
        (r"(\[splits\.train\]\nsequences = )\d+\nframes_per_sequence = \d+",
         rf"\g<1>{train_sequences}\nframes_per_sequence = {train_frames}"),
        (r"(\[splits\.test\]\nsequences = )\d+\nframes_per_sequence = \d+",
         rf"\g<1>{test_sequences}\nframes_per_sequence = {test_frames}"),
        (r"scenes = \{[^}]*\}", "scenes = { train = 1, test = 1 }"),
        (r"(?m)^frames = \d+", f"frames = {scene_frames}"),
        (r"clips = \{[^}]*\}", "clips = { train = 1, test = 1 }"),
        (r"(?m)^duration_ms = \d+", f"duration_ms = {clip_ms}"),
    ]
    if snow_size is not None:
        subs += [(r"(?m)^width = \d+", f"width = {snow_size[0]}"),
                 (r"(?m)^height = \d+", f"height = {snow_size[1]}")]
    if snowfall_mm_h is not None:
        subs.append((r"(?m)^snowfall_mm_h = .*$", f"snowfall_mm_h = {snowfall_mm_h}"))
    if scene_fps is not None:
        subs.append((r"(?m)^fps = [0-9.]+", f"fps = {float(scene_fps)}"))
    if scene_cache is not None:
        subs.append((r"(\[background\.synthetic\]\n)", rf'\g<1>cache = "{scene_cache}"\n'))
    for pat, rep in subs:
        t, n = re.subn(pat, rep, t)
        if n != 1:
            raise ValueError(f"recipes/demo.toml: {n} matches of {pat!r} (expected 1); update {__file__}")
    return t
