# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Settings of the node and the offline runner: one table, one validated dataclass, no ROS.

The node declares these as ROS parameters (with descriptors built from this table); the runner
reads the same names from the node's YAML parameter file, so a bag run uses exactly the
settings a live run would.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

from dvgt2_ros.model.config import PRESETS
from dvgt2_ros.model.ego_status import COMMAND_ORDERS
from dvgt2_ros.model.preprocess import RESIZE_BACKENDS
from dvgt2_ros.model.stream import NOISE
from dvgt2_ros.runtime.errors import RuntimeInputError
import yaml

DEVICES_HELP = "'auto' (cuda when available), 'cpu', 'cuda' or 'cuda:N'"
NODE_NAME = 'dvgt2'


#: name -> (default, description, read_only, (low, high) range or None)
DECLARATIONS: dict[str, tuple[Any, str, bool, tuple | None]] = {
    'camera_topics': (['cam_front/image_rect/compressed'],
                      'Camera topics in the model view order (the order the checkpoint was '
                      'trained with); sensor_msgs/Image or CompressedImage', True, None),
    'camera_transports': ([''], "Per topic 'raw' (Image) or 'compressed' (CompressedImage); "
                          "empty: 'compressed' for topics ending in /compressed, else 'raw'",
                          True, None),
    'checkpoint': ('', 'Official DVGT-2 checkpoint (.pt/.safetensors, plain or under "model");'
                   ' empty runs the tiny preset with random weights (UNTRAINED output)', True,
                   None),
    'preset': ('dvgt2', f'Architecture of the checkpoint: one of {sorted(PRESETS)}', True, None),
    'config_json': ('', 'Official constructor arguments (tiny_config.json form) for a '
                    'checkpoint of another size; overrides preset', True, None),
    'device': ('auto', f'Torch device: {DEVICES_HELP}', True, None),
    'dtype': ('auto', "'float32', 'bfloat16' (autocast, heads in fp32) or 'auto' (bfloat16 on "
              'CUDA with compute capability >= 8, else float32)', True, None),
    'window': (4, 'Sliding window W: frames each frame attends to, itself included', True,
               (1, 47)),
    'noise': ('zero', f'Diffusion noise: one of {list(NOISE)} (zero = deterministic)', True, None),
    'seed': (0, 'Seed of the random diffusion noise', True, None),
    'top_k': (3, 'Trajectory candidates published on ~/trajectory_candidates', True,
              (1, 20)),
    'sync_slop': (0.1, 'Largest spread (s) of the camera stamps in one synchronised set', False,
                  (0.0, 1.0)),
    'sync_queue_size': (10, 'Messages kept per camera while waiting for a match', True,
                        (1, 100)),
    'model_rate_hz': (2.0, 'Model frames per second of header time (DVGT-2 was trained at 2 Hz);'
                      ' 0 runs every synchronised set', True,
                      (0.0, 100.0)),
    'max_gap': (2.0, 'Reset the stream when accepted frames are further apart (s)', True,
                (0.01, 3600.0)),
    'backwards_jump': (1.0, 'A stamp older than the newest by more than this (s) is a time jump'
                       ' (looping bag): queues are cleared and the stream is reset', True,
                       (0.0, 3600.0)),
    'base_frame': ('base_link', 'Frame of the ego vehicle (REP-105)', True, None),
    'odom_frame': ('odom', 'Frame of the accumulated odometry (REP-105)', True, None),
    'points_stride': (4, 'Publish every n-th pixel of the pointmaps in each direction', False,
                      (1, 64)),
    'points_min_conf': (1.0, 'Drop points with a confidence below this (the model gives >= 1)',
                        False, (0.0, 1e6)),
    'points_max_range': (80.0, 'Drop points farther than this from base_link (m); 0 = no limit',
                         False, (0.0, 1e4)),
    'resize_backend': ('pil', f'Image resize: one of {list(RESIZE_BACKENDS)} (pil = bit-exact '
                       'with the official loader, torch = faster, within 2/255)', True, None),
    'decode_threads': (2, 'Threads decoding and resizing camera images', True,
                       (1, 32)),
    'publish_tf': (False, 'Broadcast odom -> base_link on /tf (needs tf2_ros; off by default so '
                   'it never fights an existing localisation)', True, None),
    'odometry_topic': ('', 'nav_msgs/Odometry for the ego-status input (checkpoints fine-tuned '
                       'with ego status); empty: none', True, None),
    'acceleration_topic': ('', 'geometry_msgs/AccelStamped for the ego status; empty: '
                           'differentiate the odometry velocity', True, None),
    'command_topic': ('', 'std_msgs/UInt8 driving command (0 left, 1 straight, 2 right, '
                      '3 unknown); empty: unknown', True, None),
    'command_order': ('navsim', f'One-hot command order of the checkpoint: one of '
                      f'{sorted(COMMAND_ORDERS)}', True, None),
    'camera_timeout': (1.0, 'Warn when a camera has been silent for longer (s)', True,
                       (0.05, 3600.0)),
    'warmup': (True, 'Run one frame before subscribing so the first real frame is not slow',
               True, None),
    'untrained_warning_period': (30.0, 'Repeat the UNTRAINED warning this often (s)', True,
                                 (1.0, 86400.0)),
}


@dataclass(frozen=True)
class Settings:
    """Validated values of every entry of DECLARATIONS (same names)."""

    camera_topics: tuple[str, ...]
    camera_transports: tuple[str, ...]
    checkpoint: str
    preset: str
    config_json: str
    device: str
    dtype: str
    window: int
    noise: str
    seed: int
    top_k: int
    sync_slop: float
    sync_queue_size: int
    model_rate_hz: float
    max_gap: float
    backwards_jump: float
    base_frame: str
    odom_frame: str
    points_stride: int
    points_min_conf: float
    points_max_range: float
    resize_backend: str
    decode_threads: int
    publish_tf: bool
    odometry_topic: str
    acceleration_topic: str
    command_topic: str
    command_order: str
    camera_timeout: float
    warmup: bool
    untrained_warning_period: float


def check(name: str, value: Any) -> str | None:
    """Return why `value` is invalid for setting `name`, or None when it is fine."""
    choices = {'preset': PRESETS, 'noise': NOISE, 'resize_backend': RESIZE_BACKENDS,
               'command_order': COMMAND_ORDERS, 'dtype': ('auto', 'float32', 'bfloat16')}
    if name not in DECLARATIONS:
        return f'unknown setting {name!r}'
    if name in choices and value not in choices[name]:
        return f'{name} must be one of {sorted(choices[name])}, got {value!r}'
    if name == 'device' and not (value in ('auto', 'cpu', 'cuda') or (
            isinstance(value, str) and value.startswith('cuda:') and value[5:].isdigit())):
        return f'device must be {DEVICES_HELP}, got {value!r}'
    if name == 'camera_topics' and (not value or any(not t for t in value)):
        return f'camera_topics must list at least one non-empty topic, got {list(value)!r}'
    if name in ('base_frame', 'odom_frame') and not value:
        return f'{name} must not be empty'
    default, _, _, bounds = DECLARATIONS[name]
    if isinstance(default, bool) != isinstance(value, bool) or (
            isinstance(default, int) and not isinstance(value, int)) or (
            isinstance(default, float) and not isinstance(value, (int, float))) or (
            isinstance(default, str) and not isinstance(value, str)) or (
            isinstance(default, list) and not isinstance(value, (list, tuple))):
        return f'{name} must be a {type(default).__name__}, got {value!r}'
    if bounds is not None and not bounds[0] <= value <= bounds[1]:
        return f'{name} must lie in [{bounds[0]}, {bounds[1]}], got {value!r}'
    return None


def settings_from_mapping(values: Mapping[str, Any]) -> Settings:
    """Validate values (missing names take their defaults) into Settings.

    Raises:
        RuntimeInputError: an unknown name or an invalid value, both named in the message.
    """
    merged = {name: spec[0] for name, spec in DECLARATIONS.items()}
    merged.update(values)
    for name, value in merged.items():
        reason = check(name, value)
        if reason:
            raise RuntimeInputError(reason)
    topics = tuple(merged['camera_topics'])
    transports = tuple(t for t in merged['camera_transports'] if t)
    if not transports:
        transports = tuple('compressed' if t.rstrip('/').endswith('/compressed') else 'raw'
                           for t in topics)
    if len(transports) != len(topics) or set(transports) - {'raw', 'compressed'}:
        raise RuntimeInputError(f'camera_transports must be empty or one of raw/compressed per '
                                f'camera topic ({len(topics)} topics), got {list(transports)!r}')
    if len(set(topics)) != len(topics):
        raise RuntimeInputError(f'camera_topics contains duplicates: {list(topics)!r}')
    merged.update(camera_topics=topics, camera_transports=transports)
    for f in fields(Settings):
        if f.type == 'float':
            merged[f.name] = float(merged[f.name])
    return Settings(**merged)


def load_params_yaml(path: str | Path, node_name: str = NODE_NAME) -> dict[str, Any]:
    """Read the ros__parameters of `node_name` (or of '/**') from a ROS params file."""
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise RuntimeInputError(f'cannot read parameter file {str(path)!r}: {exc}') from None
    values: dict[str, Any] = {}
    for key in ('/**', node_name, f'/{node_name}'):
        section = data.get(key, {})
        if isinstance(section, Mapping):
            values.update(section.get('ros__parameters', {}) or {})
    if not values:
        raise RuntimeInputError(f'{str(path)!r} has no ros__parameters for {node_name!r} or "/**"')
    return values
