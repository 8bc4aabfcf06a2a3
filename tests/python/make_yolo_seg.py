"""Builds small deterministic ONNX models with exactly the Ultralytics YOLO-seg interface,
for testing seamap's server-side segmentation with a real ONNX Runtime.

The models find red things as class 0 ("red") and blue things as class 1 ("blue"):
  redness  = R - 1.5 max(G, B),  blueness = B - 1.5 max(R, G)   (inputs RGB in [0, 1])
  prototype k (k = 0, 1) = average over 4 x 4 cells of 40 (colourness_k - 0.08), the rest 0
  one anchor per class: its box bounds the cells whose prototype is positive, its score is
  the largest sigmoid(prototype) (about 0 when nothing of that colour is seen), its mask
  coefficients pick prototype k.
Outputs: output0 [1, 4 + 2 + 32, 2] (cx, cy, w, h in input pixels; scores; coefficients),
output1 [1, 32, H/4, W/4]. Metadata: names, imgsz, stride, task, as Ultralytics writes them.

Usage: make_yolo_seg.py OUT_DIR   writes yolo-seg-fixed.onnx (1x3x640x640),
yolo-seg-dynamic.onnx (1x3xHxW) and yolo-seg-bad-protos.onnx (16 prototypes: refused).
"""
import pathlib
import sys

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OPSET = 17
GAIN = 40.0
THRESHOLD = 0.08
STRIDE_PROTO = 4
BIG = 1.0e6


def const(name, value, dtype=np.float32):
    return numpy_helper.from_array(np.asarray(value, dtype=dtype), name)


def build(height, width, prototypes=32):
    nodes, inits = [], []
    inits += [
        const("split3", [1, 1, 1], np.int64),
        const("k15", 1.5),
        const("thr", THRESHOLD),
        const("gain", GAIN),
        const("zero", 0.0),
        const("one", 1.0),
        const("big", BIG),
        const("cell", float(STRIDE_PROTO)),
        const("half", 0.5),
        const("i0", 0, np.int64),
        const("i1", 1, np.int64),
        const("i2", [2], np.int64),
        const("i3", [3], np.int64),
        const("scalar_shape", [1, 1, 1], np.int64),
        const("rest_repeats", [1, prototypes - 2, 1, 1], np.int64),
    ]
    n = nodes.append
    n(helper.make_node("Split", ["images", "split3"], ["R", "G", "B"], axis=1))
    for name, main, a, b in [("red", "R", "G", "B"), ("blue", "B", "R", "G")]:
        n(helper.make_node("Max", [a, b], [f"{name}_other"]))
        n(helper.make_node("Mul", [f"{name}_other", "k15"], [f"{name}_other15"]))
        n(helper.make_node("Sub", [main, f"{name}_other15"], [f"{name}_ness"]))
        n(helper.make_node("Sub", [f"{name}_ness", "thr"], [f"{name}_centred"]))
        n(helper.make_node("Mul", [f"{name}_centred", "gain"], [f"{name}_logit"]))
        n(helper.make_node(
            "AveragePool", [f"{name}_logit"], [f"{name}_proto"],
            kernel_shape=[STRIDE_PROTO, STRIDE_PROTO], strides=[STRIDE_PROTO, STRIDE_PROTO],
        ))
        # Cells inside the object: sigmoid(logit) ~ 1; profiles along x and y.
        n(helper.make_node("Sigmoid", [f"{name}_proto"], [f"{name}_p"]))
        n(helper.make_node("ReduceMax", [f"{name}_p"], [f"{name}_score4"], keepdims=1, axes=[1, 2, 3]))
        n(helper.make_node("Reshape", [f"{name}_score4", "scalar_shape"], [f"{name}_score"]))
        for axis, idx in [("x", "i3"), ("y", "i2")]:
            # profile: [1,1,1,w] for x (max over rows), [1,1,h,1] for y
            n(helper.make_node("ReduceMax", [f"{name}_p"], [f"{name}_{axis}prof4"], keepdims=1,
                               axes=[2] if axis == "x" else [3]))
            n(helper.make_node("Flatten", [f"{name}_{axis}prof4"], [f"{name}_{axis}prof"], axis=0))
            n(helper.make_node("Round", [f"{name}_{axis}prof"], [f"{name}_{axis}in"]))
            # cell indices 0..len-1 along the axis
            n(helper.make_node("Shape", [f"{name}_p"], [f"{name}_{axis}shape"]))
            n(helper.make_node("Gather", [f"{name}_{axis}shape", idx], [f"{name}_{axis}len1"], axis=0))
            n(helper.make_node("Squeeze", [f"{name}_{axis}len1"], [f"{name}_{axis}len"]))
            n(helper.make_node("Range", ["i0", f"{name}_{axis}len", "i1"], [f"{name}_{axis}idx64"]))
            n(helper.make_node("Cast", [f"{name}_{axis}idx64"], [f"{name}_{axis}idx"], to=TensorProto.FLOAT))
            n(helper.make_node("Mul", [f"{name}_{axis}idx", "cell"], [f"{name}_{axis}lo"]))
            n(helper.make_node("Add", [f"{name}_{axis}lo", "cell"], [f"{name}_{axis}hi"]))
            n(helper.make_node("Sub", ["one", f"{name}_{axis}in"], [f"{name}_{axis}out"]))
            n(helper.make_node("Mul", [f"{name}_{axis}out", "big"], [f"{name}_{axis}pen"]))
            n(helper.make_node("Add", [f"{name}_{axis}lo", f"{name}_{axis}pen"], [f"{name}_{axis}lo_p"]))
            n(helper.make_node("Sub", [f"{name}_{axis}hi", f"{name}_{axis}pen"], [f"{name}_{axis}hi_p"]))
            n(helper.make_node("ReduceMin", [f"{name}_{axis}lo_p"], [f"{name}_{axis}min"], keepdims=0))
            n(helper.make_node("ReduceMax", [f"{name}_{axis}hi_p"], [f"{name}_{axis}max"], keepdims=0))
            n(helper.make_node("Add", [f"{name}_{axis}min", f"{name}_{axis}max"], [f"{name}_{axis}sum"]))
            n(helper.make_node("Mul", [f"{name}_{axis}sum", "half"], [f"{name}_c{axis}0"]))
            n(helper.make_node("Sub", [f"{name}_{axis}max", f"{name}_{axis}min"], [f"{name}_{axis}size0"]))
            n(helper.make_node("Reshape", [f"{name}_c{axis}0", "scalar_shape"], [f"{name}_c{axis}"]))
            n(helper.make_node("Reshape", [f"{name}_{axis}size0", "scalar_shape"], [f"{name}_{axis}size"]))
    # Anchor columns [1, 38, 1].
    zero3 = "zero3"
    n(helper.make_node("Reshape", ["zero", "scalar_shape"], [zero3]))
    one3 = "one3"
    n(helper.make_node("Reshape", ["one", "scalar_shape"], [one3]))
    for k, name in enumerate(["red", "blue"]):
        scores = [f"{name}_score" if c == k else zero3 for c in range(2)]
        coefficients = [one3 if c == k else zero3 for c in range(prototypes)]
        n(helper.make_node(
            "Concat",
            [f"{name}_cx", f"{name}_cy", f"{name}_xsize", f"{name}_ysize"] + scores + coefficients,
            [f"anchor{k}"], axis=1,
        ))
    n(helper.make_node("Concat", ["anchor0", "anchor1"], ["output0"], axis=2))
    # Prototypes: red, blue, then zeros.
    n(helper.make_node("Mul", ["red_proto", "zero"], ["zero_proto"]))
    n(helper.make_node("Tile", ["zero_proto", "rest_repeats"], ["zero_protos"]))
    n(helper.make_node("Concat", ["red_proto", "blue_proto", "zero_protos"], ["output1"], axis=1))

    proto_h = height // STRIDE_PROTO if isinstance(height, int) else "proto_h"
    proto_w = width // STRIDE_PROTO if isinstance(width, int) else "proto_w"
    graph = helper.make_graph(
        nodes, "yolo-seg-colours",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, height, width])],
        [
            helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4 + 2 + prototypes, 2]),
            helper.make_tensor_value_info("output1", TensorProto.FLOAT, [1, prototypes, proto_h, proto_w]),
        ],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="seamap tests")
    model.ir_version = 8
    for key, value in {
        "names": "{0: 'red', 1: 'blue'}",
        "imgsz": "[640, 640]",
        "stride": "32",
        "task": "segment",
        "description": "seamap test model: red and blue things",
    }.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model


def main():
    out = pathlib.Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    onnx.save(build(640, 640), out / "yolo-seg-fixed.onnx")
    onnx.save(build("height", "width"), out / "yolo-seg-dynamic.onnx")
    onnx.save(build(640, 640, prototypes=16), out / "yolo-seg-bad-protos.onnx")


if __name__ == "__main__":
    main()
