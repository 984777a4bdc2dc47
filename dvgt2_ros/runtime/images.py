# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Camera message payloads -> RGB uint8 arrays, without cv_bridge.

Raw images (sensor_msgs/Image) honour `step` (row padding; the accepted encodings are all 8-bit,
so `is_bigendian` does not matter); compressed
images (sensor_msgs/CompressedImage) are recognised by their magic bytes (JPEG, PNG), whatever
the `format` string says, and decoded with Pillow. Every failure is a RuntimeInputError that
names the source and the offending value; truncated or corrupt data is never decoded silently.
"""

from __future__ import annotations

from dataclasses import dataclass
import io

from dvgt2_ros.runtime.errors import RuntimeInputError
import numpy as np
from PIL import Image, UnidentifiedImageError

#: Raw encodings we accept: channels and the index order that gives RGB.
RAW_ENCODINGS = {
    'rgb8': (3, (0, 1, 2)),
    'bgr8': (3, (2, 1, 0)),
    'rgba8': (4, (0, 1, 2)),
    'bgra8': (4, (2, 1, 0)),
    'mono8': (1, (0, 0, 0)),
}
JPEG_MAGIC = b'\xff\xd8\xff'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


@dataclass(frozen=True)
class RawImage:
    """The fields of a sensor_msgs/Image that decoding needs."""

    encoding: str
    height: int
    width: int
    step: int
    data: bytes | bytearray | memoryview | np.ndarray
    is_bigendian: bool = False


@dataclass(frozen=True)
class CompressedImage:
    """The fields of a sensor_msgs/CompressedImage that decoding needs."""

    format: str  # noqa: A003 - the sensor_msgs/CompressedImage field name
    data: bytes | bytearray | memoryview | np.ndarray


def _buffer(data) -> memoryview:
    if isinstance(data, np.ndarray):
        return memoryview(np.ascontiguousarray(data, dtype=np.uint8)).cast('B')
    return memoryview(data).cast('B')


def decode_raw(image: RawImage, source: str = 'image') -> np.ndarray:
    """Decode a raw image to RGB uint8 [H, W, 3] (a copy; row padding removed)."""
    encoding = image.encoding.lower()
    if encoding not in RAW_ENCODINGS:
        raise RuntimeInputError(f'{source}: unsupported encoding {image.encoding!r} (supported: '
                                f'{", ".join(RAW_ENCODINGS)})')
    channels, order = RAW_ENCODINGS[encoding]
    height, width, step = image.height, image.width, image.step
    if height <= 0 or width <= 0:
        raise RuntimeInputError(f'{source}: empty image {width!r}x{height!r}')
    if step < width * channels:
        raise RuntimeInputError(f'{source}: step {step!r} is smaller than width * channels = '
                                f'{width * channels!r} for {encoding!r}')
    buffer = _buffer(image.data)
    if len(buffer) < step * height:
        raise RuntimeInputError(f'{source}: data has {len(buffer)!r} bytes, expected step * height'
                                f' = {step * height!r}')
    rows = np.frombuffer(buffer, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, :width * channels].reshape(height, width, channels)
    return np.ascontiguousarray(pixels[:, :, order])


def decode_compressed(image: CompressedImage, source: str = 'image') -> np.ndarray:
    """Decode a JPEG or PNG payload to RGB uint8 [H, W, 3]."""
    return np.array(decode_compressed_pil(image, source))


def decode_compressed_pil(image: CompressedImage, source: str = 'image') -> Image.Image:
    """Decode a JPEG or PNG payload to an RGB PIL image (what the PIL resize wants)."""
    payload = bytes(_buffer(image.data))
    if payload.startswith(JPEG_MAGIC):
        kind = 'JPEG'
    elif payload.startswith(PNG_MAGIC):
        kind = 'PNG'
    else:
        raise RuntimeInputError(f'{source}: compressed data (format {image.format!r}, '
                                f'{len(payload)!r} bytes, starting {payload[:4].hex()!r}) is '
                                'neither JPEG nor PNG')
    try:
        decoded = Image.open(io.BytesIO(payload))
        decoded.load()
        if decoded.mode == 'RGBA':
            white = Image.new('RGBA', decoded.size, (255, 255, 255, 255))
            decoded = Image.alpha_composite(white, decoded)
        return decoded if decoded.mode == 'RGB' else decoded.convert('RGB')
    except (OSError, UnidentifiedImageError, ValueError, SyntaxError) as exc:
        raise RuntimeInputError(f'{source}: corrupt {kind} ({len(payload)!r} bytes, format '
                                f'{image.format!r}): {exc}') from None


def decode(image: RawImage | CompressedImage, source: str = 'image') -> np.ndarray:
    """Decode either kind of camera payload to RGB uint8 [H, W, 3]."""
    if isinstance(image, RawImage):
        return decode_raw(image, source)
    return decode_compressed(image, source)
