#!/usr/bin/env python3
"""Generates the tiny synthetic ONNX graphs in models/test/ that the perception tests run.

Every graph's outputs are simple, known functions of its input (or constants), so the Rust tests
can check pre-processing, the inverse letterbox/crop mapping and each family's decoding exactly.
The generated files are committed: CI never needs the `onnx` package.

    .local/venv/bin/pip install onnx
    .local/venv/bin/python scripts/make_test_onnx.py        # rewrites models/test/*.onnx

The constants below are mirrored in tests/perceive_synthetic.rs; change both together.
"""

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

OUT = Path(__file__).resolve().parent.parent / "models" / "test"
OPSET = 18
F32 = TensorProto.FLOAT


def const(name, array):
    return helper.make_node("Constant", [], [name], value=numpy_helper.from_array(np.asarray(array), name))


def save(name, nodes, inputs, outputs, initializers=()):
    graph = helper.make_graph(nodes, name, inputs, outputs, initializer=list(initializers))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="mocap")
    model.ir_version = 8
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, OUT / f"{name}.onnx")


def zero_dependence(input_name, out_name, axes):
    """0 · mean(input): keeps a constant output tied to the input (and its batch size)."""
    return [
        const(f"{out_name}_axes", np.array(axes, dtype=np.int64)),
        helper.make_node("ReduceMean", [input_name, f"{out_name}_axes"], [f"{out_name}_mean"], keepdims=0),
        const(f"{out_name}_zero", np.array(0.0, dtype=np.float32)),
        helper.make_node("Mul", [f"{out_name}_mean", f"{out_name}_zero"], [out_name]),
    ]


def depth_mean_nchw():
    """Depth-Anything layout: [1,3,h,w] -> predicted_depth [1,h,w] = mean over channels."""
    x = helper.make_tensor_value_info("pixel_values", F32, [1, 3, "h", "w"])
    y = helper.make_tensor_value_info("predicted_depth", F32, [1, "h", "w"])
    nodes = [
        const("axes", np.array([1], dtype=np.int64)),
        helper.make_node("ReduceMean", ["pixel_values", "axes"], ["predicted_depth"], keepdims=0),
    ]
    save("depth_mean_nchw", nodes, [x], [y])


def depth_metric_nhwc():
    """Metric depth, DPT-like 4D output: [1,h,w,3] -> depth [1,1,h,w] = 1 + mean over channels."""
    x = helper.make_tensor_value_info("image", F32, [1, "h", "w", 3])
    y = helper.make_tensor_value_info("depth", F32, [1, 1, "h", "w"])
    nodes = [
        const("axes", np.array([3], dtype=np.int64)),
        helper.make_node("ReduceMean", ["image", "axes"], ["mean"], keepdims=1),  # [1,h,w,1]
        helper.make_node("Transpose", ["mean"], ["mean_t"], perm=[0, 3, 1, 2]),
        const("one", np.array(1.0, dtype=np.float32)),
        helper.make_node("Add", ["mean_t", "one"], ["depth"]),
    ]
    save("depth_metric_nhwc", nodes, [x], [y])


def nan_depth():
    """A broken model: every output value is NaN."""
    x = helper.make_tensor_value_info("pixel_values", F32, [1, 3, "h", "w"])
    y = helper.make_tensor_value_info("predicted_depth", F32, [1, "h", "w"])
    nodes = [
        const("axes", np.array([1], dtype=np.int64)),
        helper.make_node("ReduceMean", ["pixel_values", "axes"], ["mean"], keepdims=0),
        const("nan", np.array(np.nan, dtype=np.float32)),
        helper.make_node("Mul", ["mean", "nan"], ["predicted_depth"]),
    ]
    save("nan_depth", nodes, [x], [y])


# YOLO-pose: 8 anchors in a 64x64 input, channels first [1, 56, 8].
# Anchors 0 and 1 overlap (IoU 0.81): NMS keeps 0 (score 0.9). Anchor 2 is a second person (0.8).
# Anchor 3 scores below the threshold. The rest are empty.
YOLO_POSE_BOXES = [
    # cx, cy, w, h, score
    (20.0, 30.0, 16.0, 40.0, 0.9),
    (21.0, 31.0, 16.0, 40.0, 0.7),
    (48.0, 32.0, 12.0, 30.0, 0.8),
    (10.0, 10.0, 4.0, 4.0, 0.1),
]


def yolo_pose_predictions():
    pred = np.zeros((1, 56, 8), dtype=np.float32)
    for a, (cx, cy, w, h, s) in enumerate(YOLO_POSE_BOXES):
        pred[0, 0:5, a] = (cx, cy, w, h, s)
        for k in range(17):
            # keypoint k of anchor a: (cx + k - 8, cy - h/2 + 2k, 0.5 + k/100)
            pred[0, 5 + 3 * k : 8 + 3 * k, a] = (cx + k - 8, cy - h / 2 + 2 * k, 0.5 + k / 100)
    return pred


def yolo_pose():
    x = helper.make_tensor_value_info("images", F32, [1, 3, 64, 64])
    y = helper.make_tensor_value_info("output0", F32, [1, 56, 8])
    nodes = zero_dependence("images", "dep", [1, 2, 3])  # [1]
    nodes += [
        const("pred", yolo_pose_predictions()),
        const("shape", np.array([1, 1, 1], dtype=np.int64)),
        helper.make_node("Reshape", ["dep", "shape"], ["dep3"]),
        helper.make_node("Add", ["pred", "dep3"], ["output0"]),
    ]
    save("yolo_pose", nodes, [x], [y])


# YOLO-seg, one class: output0 [1, 4 + 1 + 2, 4] (box, person score, 2 coefficients),
# output1 [1, 2, 16, 16] prototypes over the 64x64 input (stride 4).
# Prototype 0 is +8 in the left half and -8 in the right; prototype 1 is +8 in the top half and -8 in the
# bottom. Anchor 0: box x 4..28, y 8..56, coefficients (1, 0): mask = left half inside the box.
# Anchor 1: box x 36..60, y 4..36, coefficients (0, 1): mask = top half inside the box.
YOLO_SEG_ANCHORS = [
    # cx, cy, w, h, score, c0, c1
    (16.0, 32.0, 24.0, 48.0, 0.9, 1.0, 0.0),
    (48.0, 20.0, 24.0, 32.0, 0.8, 0.0, 1.0),
    (48.0, 20.0, 24.0, 32.0, 0.05, 0.0, 1.0),
]


def yolo_seg():
    x = helper.make_tensor_value_info("images", F32, [1, 3, 64, 64])
    y0 = helper.make_tensor_value_info("output0", F32, [1, 7, 4])
    y1 = helper.make_tensor_value_info("output1", F32, [1, 2, 16, 16])
    pred = np.zeros((1, 7, 4), dtype=np.float32)
    for a, row in enumerate(YOLO_SEG_ANCHORS):
        pred[0, :, a] = row
    protos = np.full((1, 2, 16, 16), -8.0, dtype=np.float32)
    protos[0, 0, :, :8] = 8.0
    protos[0, 1, :8, :] = 8.0
    nodes = zero_dependence("images", "dep", [1, 2, 3])
    nodes += [
        const("pred", pred),
        const("protos", protos),
        const("shape", np.array([1, 1, 1], dtype=np.int64)),
        helper.make_node("Reshape", ["dep", "shape"], ["dep3"]),
        helper.make_node("Add", ["pred", "dep3"], ["output0"]),
        const("shape4", np.array([1, 1, 1, 1], dtype=np.int64)),
        helper.make_node("Reshape", ["dep", "shape4"], ["dep4"]),
        helper.make_node("Add", ["protos", "dep4"], ["output1"]),
    ]
    save("yolo_seg", nodes, [x], [y0, y1])


def mask_topdown():
    """Top-down person masks: [B,32,32,3] -> mask [B,32,32,1] = the red channel (as a probability)."""
    x = helper.make_tensor_value_info("crop", F32, ["batch", 32, 32, 3])
    y = helper.make_tensor_value_info("mask", F32, ["batch", 32, 32, 1])
    nodes = [
        const("starts", np.array([0], dtype=np.int64)),
        const("ends", np.array([1], dtype=np.int64)),
        const("axes", np.array([3], dtype=np.int64)),
        helper.make_node("Slice", ["crop", "starts", "ends", "axes"], ["mask"]),
    ]
    save("mask_topdown", nodes, [x], [y])


def label_map():
    """Instance label maps: [1,3,h,w] -> labels [1,h,w] = the red channel (values are labels)."""
    x = helper.make_tensor_value_info("image", F32, [1, 3, "h", "w"])
    y = helper.make_tensor_value_info("labels", F32, [1, "h", "w"])
    nodes = [
        const("starts", np.array([0], dtype=np.int64)),
        const("ends", np.array([1], dtype=np.int64)),
        const("axes", np.array([1], dtype=np.int64)),
        helper.make_node("Slice", ["image", "starts", "ends", "axes"], ["red"]),
        helper.make_node("Squeeze", ["red", "axes"], ["labels"]),
    ]
    save("label_map", nodes, [x], [y])


def regressor_crop_rotmat():
    """HMR2-style crop regressor on [B,3,32,32] crops; m = mean of the crop (per batch item):
    global_orient [B,1,3,3] = Rx(m); body_pose [B,23,3,3] = identity; betas [B,10] = m·(1..10);
    pred_cam [B,3] = (m, 0.1, -0.2)."""
    x = helper.make_tensor_value_info("crop", F32, ["batch", 3, 32, 32])
    outs = [
        helper.make_tensor_value_info("global_orient", F32, ["batch", 1, 3, 3]),
        helper.make_tensor_value_info("body_pose", F32, ["batch", 23, 3, 3]),
        helper.make_tensor_value_info("betas", F32, ["batch", 10]),
        helper.make_tensor_value_info("pred_cam", F32, ["batch", 3]),
    ]
    nodes = [
        const("axes", np.array([1, 2, 3], dtype=np.int64)),
        helper.make_node("ReduceMean", ["crop", "axes"], ["m1"], keepdims=0),  # [B]
        const("ax1", np.array([1], dtype=np.int64)),
        helper.make_node("Unsqueeze", ["m1", "ax1"], ["m"]),  # [B,1]
        helper.make_node("Cos", ["m"], ["c"]),
        helper.make_node("Sin", ["m"], ["s"]),
        const("zero", np.array(0.0, dtype=np.float32)),
        const("one", np.array(1.0, dtype=np.float32)),
        helper.make_node("Mul", ["m", "zero"], ["z"]),  # [B,1] zeros
        helper.make_node("Add", ["z", "one"], ["o"]),  # [B,1] ones
        helper.make_node("Neg", ["s"], ["ns"]),
        helper.make_node("Concat", ["o", "z", "z", "z", "c", "ns", "z", "s", "c"], ["r9"], axis=1),
        const("rshape", np.array([-1, 1, 3, 3], dtype=np.int64)),
        helper.make_node("Reshape", ["r9", "rshape"], ["global_orient"]),
        const("eye", np.tile(np.eye(3, dtype=np.float32), (1, 23, 1, 1))),
        const("zshape", np.array([-1, 1, 1, 1], dtype=np.int64)),
        helper.make_node("Reshape", ["z", "zshape"], ["z4"]),
        helper.make_node("Add", ["eye", "z4"], ["body_pose"]),
        const("ramp", np.arange(1, 11, dtype=np.float32).reshape(1, 10)),
        helper.make_node("Mul", ["m", "ramp"], ["betas"]),
        const("cam_rest", np.array([[0.0, 0.1, -0.2]], dtype=np.float32)),
        const("cam_pick", np.array([[1.0, 0.0, 0.0]], dtype=np.float32)),
        helper.make_node("Mul", ["m", "cam_pick"], ["cam_s"]),
        helper.make_node("Add", ["cam_s", "cam_rest"], ["pred_cam"]),
    ]
    save("regressor_crop_rotmat", nodes, [x], outs)


# Whole-image regressor (ROMP/BEV-like): 3 person slots, slot 1 below the score threshold.
SLOT_SCORES = [0.9, 0.1, 0.7]


def regressor_slots():
    x = helper.make_tensor_value_info("image", F32, [1, 3, 64, 64])
    outs = [
        helper.make_tensor_value_info("smpl_thetas", F32, [1, 3, 72]),
        helper.make_tensor_value_info("smpl_betas", F32, [1, 3, 10]),
        helper.make_tensor_value_info("cam", F32, [1, 3, 3]),
        helper.make_tensor_value_info("scores", F32, [1, 3]),
    ]
    thetas = np.zeros((1, 3, 72), dtype=np.float32)
    betas = np.zeros((1, 3, 10), dtype=np.float32)
    cams = np.zeros((1, 3, 3), dtype=np.float32)
    for i in range(3):
        thetas[0, i, :] = (np.arange(72) + 100 * i) / 1000.0
        betas[0, i, :] = (np.arange(10) - i) / 10.0
        cams[0, i, :] = (0.5 + i, 0.1 * i, -0.1 * i)
    nodes = zero_dependence("images_dep_in", "dep", [1, 2, 3])
    nodes[1].input[0] = "image"
    nodes += [const("shape3", np.array([1, 1, 1], dtype=np.int64)), helper.make_node("Reshape", ["dep", "shape3"], ["dep3"])]
    nodes += [const("shape2", np.array([1, 1], dtype=np.int64)), helper.make_node("Reshape", ["dep", "shape2"], ["dep2"])]
    for name, value, d in (("smpl_thetas", thetas, "dep3"), ("smpl_betas", betas, "dep3"), ("cam", cams, "dep3")):
        nodes += [const(f"{name}_c", value), helper.make_node("Add", [f"{name}_c", d], [name])]
    nodes += [
        const("scores_c", np.array([SLOT_SCORES], dtype=np.float32)),
        helper.make_node("Add", ["scores_c", "dep2"], ["scores"]),
    ]
    save("regressor_slots", nodes, [x], outs)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    depth_mean_nchw()
    depth_metric_nhwc()
    nan_depth()
    yolo_pose()
    yolo_seg()
    mask_topdown()
    label_map()
    regressor_crop_rotmat()
    regressor_slots()
    # Not ONNX at all: the loader must say so and name the model.
    (OUT / "corrupt.onnx").write_bytes(b"not an onnx file\n")
    for path in sorted(OUT.glob("*.onnx")):
        print(f"{path.relative_to(OUT.parent.parent)}  {path.stat().st_size} bytes")


if __name__ == "__main__":
    main()
