# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Decoding raw and compressed camera payloads."""

import io

from dvgt2_ros.runtime import RuntimeInputError
from dvgt2_ros.runtime.images import CompressedImage, decode, RawImage
import numpy as np
from PIL import Image
import pytest

RGB = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)


def padded(pixels, step):
    rows = np.zeros((pixels.shape[0], step), dtype=np.uint8)
    rows[:, :pixels.shape[1] * pixels.shape[2]] = pixels.reshape(pixels.shape[0], -1)
    return rows.tobytes()


@pytest.mark.parametrize('encoding, pixels', [
    ('rgb8', RGB), ('bgr8', RGB[..., ::-1]),
    ('rgba8', np.concatenate([RGB, np.full((4, 5, 1), 7, np.uint8)], -1)),
    ('bgra8', np.concatenate([RGB[..., ::-1], np.full((4, 5, 1), 7, np.uint8)], -1)),
])
def test_colour_encodings_with_row_padding(encoding, pixels):
    step = pixels.shape[1] * pixels.shape[2] + 3
    image = RawImage(encoding, 4, 5, step, padded(pixels, step))
    assert np.array_equal(decode(image), RGB)


def test_mono8_is_replicated_to_rgb():
    grey = RGB[..., 0]
    out = decode(RawImage('mono8', 4, 5, 5, grey.tobytes()))
    assert np.array_equal(out, np.repeat(grey[..., None], 3, axis=-1))


def test_raw_errors_name_the_value():
    with pytest.raises(RuntimeInputError, match="'yuv422'"):
        decode(RawImage('yuv422', 4, 5, 10, bytes(40)), 'cam_front')
    with pytest.raises(RuntimeInputError, match='step 10 is smaller'):
        decode(RawImage('rgb8', 4, 5, 10, bytes(60)))
    with pytest.raises(RuntimeInputError, match='cam_front: data has 59 bytes, expected'):
        decode(RawImage('rgb8', 4, 5, 15, bytes(59)), 'cam_front')


@pytest.mark.parametrize('fmt', ['JPEG', 'PNG'])
def test_compressed_payloads_decode_whatever_the_format_string(fmt):
    buffer = io.BytesIO()
    Image.fromarray(RGB).save(buffer, fmt, quality=100)
    out = decode(CompressedImage('rgb8; compressed bgr8', buffer.getvalue()))
    assert out.shape == (4, 5, 3)
    if fmt == 'PNG':
        assert np.array_equal(out, RGB)


def test_corrupt_and_unknown_payloads_are_errors():
    buffer = io.BytesIO()
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (64, 64, 3), np.uint8)).save(
        buffer, 'JPEG')
    truncated = buffer.getvalue()[:len(buffer.getvalue()) // 2]
    with pytest.raises(RuntimeInputError, match='cam_back: corrupt JPEG'):
        decode(CompressedImage('jpeg', truncated), 'cam_back')
    with pytest.raises(RuntimeInputError, match='neither JPEG nor PNG'):
        decode(CompressedImage('jpeg', b'GIF89a....'))
