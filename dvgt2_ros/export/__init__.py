# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
r"""Deployment export: the streaming step as an ONNX graph, and a stream that runs it.

Layer: between `model` (which it exports and whose stream API it reuses) and `runtime` (which
can pick `OnnxStream` instead of `DVGT2Stream`). Example::

    export_onnx --checkpoint dvgt2.pt --views 6 --height 288 --width 512 --window 4 \\
        --out dvgt2_6x288x512_w4.onnx

    stream = OnnxStream('dvgt2_6x288x512_w4.onnx', StreamOptions(window=4))
    result = stream.step(Frame(images=[front, front_right, ...], stamp_ns=t))

Modules: step (the step as a function of tensors; the I/O contract), onnx_export (writing and
checking the file), opset (lowering to opset 17), metadata (what the file says about itself),
providers (onnxruntime execution providers), onnx_stream (OnnxStream), cli (export_onnx),
tensorrt (building and timing a TensorRT engine), report (fp16 error, sizes and timings).
"""

from dvgt2_ros.export.errors import ExportError
from dvgt2_ros.export.onnx_export import export_step, ExportResult
from dvgt2_ros.export.onnx_stream import ExportedModel, OnnxStream
from dvgt2_ros.export.step import StepLayout, StreamStep

__all__ = ['ExportError', 'ExportResult', 'ExportedModel', 'OnnxStream', 'StepLayout',
           'StreamStep', 'export_step']
