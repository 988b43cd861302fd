#!/usr/bin/env python3
"""Write small ONNX depth models with DPT's input/output signature (for tests and benches).

  tiny (default): input `pixel_values` float [1, 3, S, S] (S = 384), output
      `predicted_depth` [1, S, S]; three Conv+Relu layers (one with stride 2) and a
      linear Resize back to S x S. Fixed deterministic weights (numpy seed 5).
  vit: DPT-like cost: patch-16 Conv embedding (dim 768), 12 transformer blocks
      (LayerNormalization, 12-head attention, Erf-GELU MLP 4x), a Conv head and a linear
      Resize to the input size; H and W symbolic, so one model serves 256, 384 and 518.

With --ref, also writes <out>.ref.bin: the Python onnxruntime output (float32, little
endian, row-major [S, S]) for the deterministic input x[i] = sin(0.001 i) (flat index i
over [1, 3, S, S]), used by tests/it/frame_onnx.rs to check snowkey's inference numbers.
"""
import argparse
import pathlib

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17


def init(name, arr):
    return numpy_helper.from_array(np.asarray(arr, dtype=np.float32), name)


def tiny(size, input_name, out_channels):
    rng = np.random.RandomState(5)
    inits, nodes = [], []

    def conv(x, cin, cout, stride, name):
        w = rng.uniform(-1.0, 1.0, (cout, cin, 3, 3)) / np.sqrt(cin * 9)
        b = rng.uniform(0.0, 0.1, (cout,))
        inits.extend([init(name + "_w", w), init(name + "_b", b)])
        nodes.append(helper.make_node("Conv", [x, name + "_w", name + "_b"], [name],
                                      kernel_shape=[3, 3], pads=[1, 1, 1, 1],
                                      strides=[stride, stride]))
        nodes.append(helper.make_node("Relu", [name], [name + "_r"]))
        return name + "_r"

    h = conv(input_name, 3, 8, 2, "c1")
    h = conv(h, 8, 8, 1, "c2")
    h = conv(h, 8, out_channels, 1, "c3")
    inits.append(init("scales", [1.0, 1.0, 2.0, 2.0]))
    nodes.append(helper.make_node("Resize", [h, "", "scales"], ["up"], mode="linear",
                                  coordinate_transformation_mode="half_pixel"))
    if out_channels == 1:
        inits.append(numpy_helper.from_array(np.array([1], dtype=np.int64), "axes"))
        nodes.append(helper.make_node("Squeeze", ["up", "axes"], ["predicted_depth"]))
        out_shape = [1, size, size]
    else:
        nodes.append(helper.make_node("Identity", ["up"], ["predicted_depth"]))
        out_shape = [1, out_channels, size, size]
    x = helper.make_tensor_value_info(input_name, TensorProto.FLOAT, [1, 3, size, size])
    y = helper.make_tensor_value_info("predicted_depth", TensorProto.FLOAT, out_shape)
    return helper.make_graph(nodes, "tiny_dpt", [x], [y], inits)


def vit(input_name, dim=768, blocks=12, heads=12, patch=16):
    rng = np.random.RandomState(7)
    inits, nodes = [], []
    n = [0]

    def name(s):
        n[0] += 1
        return f"{s}_{n[0]}"

    def w(shape, scale):
        t = name("w")
        inits.append(init(t, rng.normal(0.0, scale, shape)))
        return t

    def const(arr, dtype=np.float32):
        t = name("c")
        inits.append(numpy_helper.from_array(np.asarray(arr, dtype=dtype), t))
        return t

    def op(kind, ins, **kw):
        out = name(kind.lower())
        nodes.append(helper.make_node(kind, ins, [out], **kw))
        return out

    def linear(x, cin, cout):
        return op("Add", [op("MatMul", [x, w((cin, cout), 1.0 / np.sqrt(cin))]), const(np.zeros(cout))])

    def layernorm(x):
        return op("LayerNormalization", [x, const(np.ones(dim)), const(np.zeros(dim))], axis=-1)

    emb = op("Conv", [input_name, w((dim, 3, patch, patch), 1.0 / np.sqrt(3 * patch * patch)),
                      const(np.zeros(dim))], kernel_shape=[patch, patch], strides=[patch, patch])
    grid_shape = op("Shape", [emb])
    tokens = op("Transpose", [op("Reshape", [emb, const([0, 0, -1], np.int64)])], perm=[0, 2, 1])
    hd = dim // heads
    x = tokens
    for _ in range(blocks):
        h = layernorm(x)
        qkv = linear(h, dim, 3 * dim)
        qkv = op("Reshape", [qkv, const([0, -1, 3, heads, hd], np.int64)])
        qkv = op("Transpose", [qkv], perm=[2, 0, 3, 1, 4])  # [3, B, heads, N, hd]
        q, k, v = (op("Gather", [qkv, const(i, np.int64)], axis=0) for i in range(3))
        att = op("Mul", [op("MatMul", [q, op("Transpose", [k], perm=[0, 1, 3, 2])]),
                         const(1.0 / np.sqrt(hd))])
        att = op("Softmax", [att], axis=-1)
        o = op("Transpose", [op("MatMul", [att, v])], perm=[0, 2, 1, 3])
        o = linear(op("Reshape", [o, const([0, 0, dim], np.int64)]), dim, dim)
        x = op("Add", [x, o])
        h = linear(layernorm(x), dim, 4 * dim)
        gelu = op("Mul", [op("Mul", [h, const(0.5)]),
                          op("Add", [op("Erf", [op("Div", [h, const(np.sqrt(2.0))])]), const(1.0)])])
        x = op("Add", [x, linear(gelu, 4 * dim, dim)])
    grid = op("Reshape", [op("Transpose", [x], perm=[0, 2, 1]), grid_shape])
    head = op("Sigmoid", [op("Conv", [grid, w((1, dim, 1, 1), 1.0 / np.sqrt(dim)), const([0.1])],
                          kernel_shape=[1, 1])])
    sizes = op("Concat", [op("Slice", [op("Shape", [head]), const([0], np.int64), const([2], np.int64)]),
                          op("Slice", [op("Shape", [input_name]), const([2], np.int64), const([4], np.int64)])],
               axis=0)
    up = op("Resize", [head, "", "", sizes], mode="linear",
            coordinate_transformation_mode="half_pixel")
    nodes.append(helper.make_node("Squeeze", [up, const([1], np.int64)], ["predicted_depth"]))
    xin = helper.make_tensor_value_info(input_name, TensorProto.FLOAT, [1, 3, "H", "W"])
    y = helper.make_tensor_value_info("predicted_depth", TensorProto.FLOAT, [1, "H", "W"])
    return helper.make_graph(nodes, "vit_dpt_like", [xin], [y], inits)


def reference_input(size):
    n = 3 * size * size
    return np.sin(0.001 * np.arange(n, dtype=np.float64)).astype(np.float32).reshape(1, 3, size, size)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="models/tiny_dpt.onnx")
    ap.add_argument("--kind", choices=["tiny", "vit"], default="tiny")
    ap.add_argument("--size", type=int, default=384, help="tiny: input side")
    ap.add_argument("--input-name", default="pixel_values")
    ap.add_argument("--out-channels", type=int, default=1, help="tiny: >1 gives a bad output shape")
    ap.add_argument("--blocks", type=int, default=12, help="vit: transformer blocks")
    ap.add_argument("--ref", action="store_true", help="also write <out>.ref.bin (Python ORT output)")
    a = ap.parse_args()
    if a.kind == "tiny":
        graph = tiny(a.size, a.input_name, a.out_channels)
    else:
        graph = vit(a.input_name, blocks=a.blocks)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="snowkey make_tiny_dpt.py")
    model.ir_version = 8
    onnx.checker.check_model(model)
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    onnx.save(model, str(tmp))
    tmp.replace(out)
    if a.ref:
        import onnxruntime as ort
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        s = ort.InferenceSession(str(out), so, providers=["CPUExecutionProvider"])
        y = s.run(None, {a.input_name: reference_input(a.size)})[0]
        ref = out.with_name(out.name + ".ref.bin")
        y.astype("<f4").tofile(ref)
        print(f"{out}: output {y.shape}, mean {y.mean():.6f}; reference in {ref}")
    else:
        print(out)


if __name__ == "__main__":
    main()
