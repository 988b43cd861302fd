#!/usr/bin/env python3
"""Write an ONNX depth model of DPT-like cost for the end-to-end bench (never downloads).

DPT's signature (input `pixel_values` [1, 3, H, W], output `predicted_depth` [1, H, W]) and
a ViT encoder of DPT-Hybrid's size by default: patch-16 Conv embedding, 12 transformer
blocks of width 768 with 12-head attention and a 4x Erf-GELU MLP, a Conv head and a linear
Resize back to the input size (the graph of make_tiny_dpt.py --kind vit). At DPT's 384 x 384
input that is 576 tokens, about 55 GMAC per frame, like ViT-B/16 (DPT-Large's ViT-L/16 is
about 3.5x more: --dim 1024 --blocks 24 --heads 16). Weights are random (seed 7): the cost
is real, the depth is not.

  py/make_dpt_bench.py --out /tmp/dpt_bench.onnx [--dim 768 --blocks 12 --heads 12]
"""
import argparse
import pathlib
import sys

import onnx
from onnx import helper

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import make_tiny_dpt  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="/tmp/dpt_bench.onnx")
    ap.add_argument("--dim", type=int, default=768)
    ap.add_argument("--blocks", type=int, default=12)
    ap.add_argument("--heads", type=int, default=12)
    a = ap.parse_args()
    if a.dim % a.heads:
        ap.error("--dim must be a multiple of --heads")
    graph = make_tiny_dpt.vit("pixel_values", dim=a.dim, blocks=a.blocks, heads=a.heads)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", make_tiny_dpt.OPSET)],
                              producer_name="snowkey make_dpt_bench.py")
    model.ir_version = 8
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    # Weights above 2 GB would need external data; ViT-L is ~1.2 GB, so one file is fine.
    onnx.save(model, str(tmp))
    onnx.checker.check_model(str(tmp))
    tmp.replace(out)
    params = sum(int(t.dims[0]) * (int(t.dims[1]) if len(t.dims) > 1 else 1) *
                 (int(t.dims[2]) * int(t.dims[3]) if len(t.dims) == 4 else 1)
                 for t in graph.initializer if len(t.dims) > 0)
    print(f"{out}: {a.blocks} blocks, width {a.dim}, {a.heads} heads, ~{params / 1e6:.0f} M parameters")


if __name__ == "__main__":
    main()
