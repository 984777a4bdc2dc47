# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""A small synthetic scene in the real nuScenes on-disk format (``make_sample_scene``).

The output is a nuScenes dataroot that the official nuscenes-devkit loads (``NuScenes``,
``get_sample_data``, ``NuScenesCanBus``) and that ``nuscenes_to_bag`` converts::

    <out>/v1.0-mini/*.json                         the 13 tables
    <out>/maps/<md5>.png                           semantic-prior mask (map table)
    <out>/samples/CAM_*/<log>__CAM_*__<utime>.jpg  key frames, 6 cameras
    <out>/samples/LIDAR_TOP/<log>__LIDAR_TOP__<utime>.pcd.bin  float32 x y z intensity ring
    <out>/sweeps/CAM_*/...jpg                      with sweeps: ~12 Hz camera frames
    <out>/can_bus/<scene>_{pose,route,vehicle_monitor}.json

The scene is ``scene-0103`` (in the real mini_val split and not on the CAN blacklist), the ego
drives forward at ~5 m/s (slowly accelerating) and turns gently left after 0.5 s; three
annotated objects (a leading car, a parked car, a pedestrian) have boxes in every key frame.
Camera calibrations follow the six nuScenes cameras (optical frames, fx ~1266 px at 1600x900,
CAM_BACK ~809 px), camera timestamps are staggered by tens of ms around the LIDAR_TOP sample
time, and every sample_data has its own ego_pose. Images are deterministic road-like renders
(sky gradient, skyline, asphalt texture and lane markings fixed in the world, so they move
with the ego), cheap enough to generate at full size with numpy + Pillow.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import hashlib
import json
import math
from pathlib import Path
import re
import shutil
import sys
from typing import Optional

from dvgt2_ros.bag.errors import BagError
from dvgt2_ros.bag.topics import NUSCENES_CAMERAS
from dvgt2_ros.cli import run_main
from dvgt2_ros.geometry import matrix_to_quat, quat_to_matrix, RDF_TO_FLU, rotation_z
from dvgt2_ros.geometry import yaw_to_quat
import numpy as np
from PIL import Image
from tqdm import tqdm

VERSION = 'v1.0-mini'
SCENE_NAME = 'scene-0103'
LOGFILE = 'n008-2018-08-01-15-16-36-0400'
LOCATION = 'boston-seaport'
START_US = 1533151603547590          # LIDAR_TOP time of the first key frame
KEY_FRAME_US = 500_000               # 2 Hz key frames
SWEEP_US = 83_333                    # ~12 Hz camera sweeps
SWEEPS_PER_GAP = 5
CAN_POSE_US = 20_000                 # 50 Hz CAN pose messages
FULL_WIDTH, FULL_HEIGHT = 1600, 900  # size the intrinsics below refer to
GRAVITY = 9.81

TABLES = ('attribute', 'calibrated_sensor', 'category', 'ego_pose', 'instance', 'log', 'map',
          'sample', 'sample_annotation', 'sample_data', 'scene', 'sensor', 'visibility')
CHANNELS = (*NUSCENES_CAMERAS, 'LIDAR_TOP')


@dataclass(frozen=True)
class CameraRig:
    """Mounting and intrinsics of one camera, close to the nuScenes values.

    Translation in base_link (metres), yaw of the optical axis about +z (degrees, 0 = forward,
    positive = left), focal length and principal point in pixels at 1600x900, and the
    key-frame trigger offset from the LIDAR_TOP sample time (microseconds).
    """

    channel: str
    translation: tuple
    yaw_deg: float
    focal: float
    cx: float
    cy: float
    offset_us: int


RIGS = {
    'CAM_FRONT': CameraRig('CAM_FRONT', (1.700, 0.016, 1.511), 0.0,
                           1266.4, 816.3, 491.5, 9_400),
    'CAM_FRONT_RIGHT': CameraRig('CAM_FRONT_RIGHT', (1.551, -0.493, 1.496), -55.0,
                                 1260.8, 808.0, 495.3, 17_600),
    'CAM_FRONT_LEFT': CameraRig('CAM_FRONT_LEFT', (1.524, 0.495, 1.509), 55.0,
                                1272.6, 826.6, 479.8, 1_300),
    'CAM_BACK': CameraRig('CAM_BACK', (0.028, 0.003, 1.579), 180.0,
                          809.2, 829.2, 481.8, 42_800),
    'CAM_BACK_RIGHT': CameraRig('CAM_BACK_RIGHT', (1.015, -0.481, 1.562), -110.0,
                                1259.5, 807.3, 501.2, 34_500),
    'CAM_BACK_LEFT': CameraRig('CAM_BACK_LEFT', (1.036, 0.485, 1.591), 110.0,
                               1256.7, 817.8, 452.0, 51_100),
}
LIDAR_TRANSLATION = (0.943713, 0.0, 1.84023)
LIDAR_YAW_DEG = -90.0                # LIDAR_TOP: x right, y forward, z up


@dataclass(frozen=True)
class SampleScene:
    """What :func:`make_sample_scene` wrote."""

    dataroot: Path
    version: str
    scene_name: str
    scene_token: str
    key_frames: int
    sweeps_per_gap: int
    width: int
    height: int
    can_bus: bool
    images: int


def _token(seed: int, *parts) -> str:
    return hashlib.md5('|'.join(str(p) for p in (seed, *parts)).encode()).hexdigest()


def camera_rotation(yaw_deg: float) -> np.ndarray:
    """Rotation base_link <- optical frame of a level camera looking along ``yaw_deg``.

    Returns:
        [3, 3] matrix.
    """
    return rotation_z(math.radians(yaw_deg)) @ RDF_TO_FLU


class EgoMotion:
    """The synthetic ego trajectory: speed v(t) = 5 + 0.25 t m/s, yaw rate ramping to 0.15 rad/s.

    Integrated on a 1 ms grid from ``t_min`` to ``t_max`` (seconds after the first key frame);
    positions in the map frame, metres.
    """

    V0 = 5.0
    ACCEL = 0.25
    YAW_RATE_MAX = 0.15
    TURN_START, TURN_RAMP = 0.5, 2.0
    ORIGIN = (411.3, 1181.8)
    YAW0 = 0.35

    def __init__(self, t_min: float, t_max: float):
        self.t = np.arange(t_min, t_max + 1e-3, 1e-3)
        yaw_rate = self.yaw_rate(self.t)
        speed = self.speed(self.t)
        self.yaw = self._integral(yaw_rate) + self.YAW0
        self.x = self._integral(speed * np.cos(self.yaw)) + self.ORIGIN[0]
        self.y = self._integral(speed * np.sin(self.yaw)) + self.ORIGIN[1]

    def _integral(self, rate: np.ndarray) -> np.ndarray:
        """Integrate ``rate`` [N] on the grid from t = 0 both ways (trapezoid): 0 at t = 0.

        Starting at t = 0 rather than at ``t_min`` makes pose(0) exactly ORIGIN.
        """
        dt = 1e-3
        i0 = int(np.argmin(np.abs(self.t)))
        out = np.zeros_like(self.t)
        out[i0 + 1:] = np.cumsum(0.5 * (rate[i0 + 1:] + rate[i0:-1]) * dt)
        out[:i0] = -np.cumsum((0.5 * (rate[1:i0 + 1] + rate[:i0]) * dt)[::-1])[::-1]
        return out

    @classmethod
    def road_axes(cls) -> tuple:
        """Return (origin [2], along [2], across [2]) of the straight road, map frame, metres.

        The road starts at ORIGIN along the initial heading YAW0; across points left.
        """
        along = np.array([math.cos(cls.YAW0), math.sin(cls.YAW0)])
        return np.array(cls.ORIGIN), along, np.array([-along[1], along[0]])

    @classmethod
    def speed(cls, t):
        """Forward speed, m/s."""
        return cls.V0 + cls.ACCEL * np.asarray(t, dtype=np.float64)

    @classmethod
    def yaw_rate(cls, t):
        """Yaw rate, rad/s (positive = left)."""
        ramp = np.clip((np.asarray(t, dtype=np.float64) - cls.TURN_START) / cls.TURN_RAMP, 0, 1)
        return cls.YAW_RATE_MAX * ramp

    def pose(self, t: float):
        """Return (x, y, yaw) at ``t`` seconds (linear interpolation of the grid)."""
        return (float(np.interp(t, self.t, self.x)), float(np.interp(t, self.t, self.y)),
                float(np.interp(t, self.t, self.yaw)))


class _Renderer:
    """Deterministic road-like images: sky, skyline, asphalt and lane marks fixed in the world."""

    HORIZON = np.array([0.78, 0.82, 0.86], dtype=np.float32)
    ZENITH = np.array([0.33, 0.52, 0.85], dtype=np.float32)

    def __init__(self, seed: int):
        rng = np.random.default_rng(seed)
        tile = rng.random((64, 64), dtype=np.float32)
        # Smooth the noise a little (box blur, wrap-around) so it reads as asphalt grain.
        tile = (tile + np.roll(tile, 1, 0) + np.roll(tile, 1, 1) + np.roll(tile, (1, 1), (0, 1)))
        self.tile = (tile / 4.0).astype(np.float32)
        self.skyline = (0.02 + 0.12 * rng.random(360)).astype(np.float32)
        self.shade = (0.35 + 0.3 * rng.random(360)).astype(np.float32)
        self.origin, self.along, self.across = EgoMotion.road_axes()

    def prepare(self, k: np.ndarray, rot: np.ndarray, cam_t, width: int, height: int) -> dict:
        """Precompute what does not change while the camera moves with the ego.

        Args:
            k: [3, 3] intrinsics, pixels.
            rot: [3, 3] rotation base_link <- optical.
            cam_t: [3] camera position in base_link, metres (z = height above the ground).

        Returns:
            per-camera arrays for :meth:`render`.
        """
        u = (np.arange(width, dtype=np.float64) + 0.5 - k[0, 2]) / k[0, 0]
        v = (np.arange(height, dtype=np.float64) + 0.5 - k[1, 2]) / k[1, 1]
        uu, vv = np.meshgrid(u, v)
        rays = np.stack([uu, vv, np.ones_like(uu)], axis=-1) @ np.asarray(rot).T
        rays = rays.reshape(-1, 3)
        norm = np.linalg.norm(rays, axis=1)
        ground = rays[:, 2] < -1e-3
        dist = -cam_t[2] / rays[ground, 2]
        elev = rays[~ground, 2] / norm[~ground]
        sky_t = np.clip(elev / 0.4, 0.0, 1.0)[:, None]
        base = np.empty((height * width, 3), dtype=np.float32)
        base[~ground] = self.HORIZON * (1.0 - sky_t) + self.ZENITH * sky_t
        return {
            'shape': (height, width, 3), 'base': base, 'ground': np.flatnonzero(ground),
            'sky': np.flatnonzero(~ground),
            'ex': (cam_t[0] + dist * rays[ground, 0]), 'ey': (cam_t[1] + dist * rays[ground, 1]),
            'haze': (1.0 - np.exp(-dist * norm[ground] / 70.0)).astype(np.float32)[:, None],
            'elev': elev.astype(np.float32),
            'azimuth': np.degrees(np.arctan2(rays[~ground, 1], rays[~ground, 0])),
        }

    def render(self, view: dict, ego_xy, ego_yaw: float, noise_seed: int) -> np.ndarray:
        """Return one [H, W, 3] uint8 image of a prepared camera at an ego pose."""
        c, s = math.cos(ego_yaw), math.sin(ego_yaw)
        ex, ey = view['ex'], view['ey']
        wx = ego_xy[0] - self.origin[0] + c * ex - s * ey
        wy = ego_xy[1] - self.origin[1] + s * ex + c * ey
        along = wx * self.along[0] + wy * self.along[1]
        across = wx * self.across[0] + wy * self.across[1]
        grain = self.tile[np.floor(wx * 8.0).astype(np.int64) % 64,
                          np.floor(wy * 8.0).astype(np.int64) % 64]
        lane = (np.abs(((across + 1.75) % 3.5) - 1.75) < 0.08) & ((along % 6.0) < 3.0)
        marks = (lane & (np.abs(across) < 6.0)) | (np.abs(np.abs(across) - 7.0) < 0.12)
        road = np.abs(across) < 7.0
        grey = 0.30 + 0.12 * grain
        colour = np.empty((len(grain), 3), dtype=np.float32)
        colour[:, 0] = np.where(road, grey, 0.25 + 0.1 * grain)
        colour[:, 1] = np.where(road, grey, 0.38 + 0.12 * grain)
        colour[:, 2] = np.where(road, grey * 1.03, 0.2 + 0.08 * grain)
        colour[marks] = (0.85, 0.85, 0.82)
        haze = view['haze']
        out = view['base'].copy()
        out[view['ground']] = colour * (1.0 - haze) + self.HORIZON * haze
        # Skyline: building heights indexed by the world azimuth of the ray.
        column = (view['azimuth'] + math.degrees(ego_yaw)).astype(np.int64) % 360
        building = view['elev'] < self.skyline[column]
        tint = np.array([1.0, 0.97, 0.95], dtype=np.float32)
        out[view['sky'][building]] = self.shade[column[building]][:, None] * tint
        rng = np.random.default_rng(noise_seed)
        out += 0.012 * rng.standard_normal(len(out), dtype=np.float32)[:, None]
        np.clip(out, 0.0, 1.0, out=out)
        return (out * 255.0 + 0.5).astype(np.uint8).reshape(view['shape'])


@dataclass
class _Object:
    """One annotated object: category, attribute, size (w, l, h) and a pose function."""

    name: str
    category: str
    attribute: str
    size: tuple


def _object_pose(obj: _Object, t: float, ego: EgoMotion):
    """World (x, y, z) centre and yaw of an object at ``t`` seconds."""
    origin, along, across = EgoMotion.road_axes()
    if obj.name == 'lead':
        x, y, yaw = ego.pose(t + 2.6)  # drives the ego's path ~14 m ahead
        xy = np.array([x, y])
    elif obj.name == 'parked':
        xy, yaw = origin + 24.0 * along - 5.2 * across, EgoMotion.YAW0
    else:  # pedestrian walking from the left kerb across the road
        xy = origin + 31.0 * along + (8.5 - 1.2 * t) * across
        yaw = EgoMotion.YAW0 - math.pi / 2
    return float(xy[0]), float(xy[1]), obj.size[2] / 2.0, float(yaw)


OBJECTS = (
    _Object('lead', 'vehicle.car', 'vehicle.moving', (1.92, 4.63, 1.71)),
    _Object('parked', 'vehicle.car', 'vehicle.parked', (1.85, 4.42, 1.58)),
    _Object('walker', 'human.pedestrian.adult', 'pedestrian.moving', (0.62, 0.71, 1.76)),
)
CATEGORIES = {'human.pedestrian.adult': (2, 'Adult subcategory.'),
              'vehicle.car': (17, 'Vehicle designed primarily for personal use.')}
ATTRIBUTES = {'vehicle.moving': 'Vehicle is moving.',
              'vehicle.parked': 'Vehicle is stationary, with no driver.',
              'pedestrian.moving': 'The human is moving.'}
VISIBILITIES = (('1', 'v0-40'), ('2', 'v40-60'), ('3', 'v60-80'), ('4', 'v80-100'))


def _lidar_points(rng, ego_pose, boxes, n_azimuth: int) -> tuple:
    """Return (points [N, 5] float32 in LIDAR_TOP, points per box) for one key frame.

    Rings hit the ground plane (downward beams) or a wall at 30 m; each box within 40 m gets
    40 points inside it.
    """
    x, y, yaw = ego_pose
    elevations = np.radians(np.linspace(-30.67, 10.67, 32))
    azimuths = np.linspace(0.0, 2 * math.pi, n_azimuth, endpoint=False)
    el, az = np.meshgrid(elevations, azimuths, indexing='ij')
    height = LIDAR_TRANSLATION[2]
    rng_m = np.where(el < -0.02, height / np.tan(-np.minimum(el, -0.02)), 30.0)
    rng_m = np.minimum(rng_m, 30.0)
    pts = np.stack([rng_m * np.cos(el) * np.cos(az), rng_m * np.cos(el) * np.sin(az),
                    rng_m * np.sin(el)], axis=-1).reshape(-1, 3)
    ring = np.repeat(np.arange(32, dtype=np.float32), n_azimuth)
    lidar_rot = rotation_z(math.radians(LIDAR_YAW_DEG))
    ego_rot = rotation_z(yaw)
    counts = []
    extra = []
    for (bx, by, bz, byaw), size in boxes:
        centre_ego = ego_rot.T @ (np.array([bx, by, bz]) - np.array([x, y, 0.0]))
        if np.linalg.norm(centre_ego[:2]) > 40.0:
            counts.append(0)
            continue
        local = (rng.random((40, 3)) - 0.5) * np.array([size[1], size[0], size[2]]) * 0.95
        in_ego = centre_ego + local @ rotation_z(byaw - yaw).T
        extra.append((in_ego - np.array(LIDAR_TRANSLATION)) @ lidar_rot)
        counts.append(40)
    if extra:
        box_pts = np.concatenate(extra)
        pts = np.concatenate([pts, box_pts])
        ring = np.concatenate([ring, np.full(len(box_pts), 16.0, np.float32)])
    intensity = rng.uniform(0.0, 100.0, len(pts)).astype(np.float32)
    cloud = np.column_stack([pts.astype(np.float32), intensity, ring]).astype(np.float32)
    return cloud, counts


def _prepare_out(out: Path, overwrite: bool) -> Path:
    """Check ``out`` and return the hidden staging folder to build in."""
    if out.exists():
        if out.is_dir() and not any(out.iterdir()):
            pass
        elif not overwrite:
            raise BagError(f'{str(out)!r} exists and is not empty; pass overwrite=True '
                           '(--overwrite) to replace a sample scene there')
        elif not (out / VERSION / 'scene.json').is_file() or not (out / 'samples').is_dir():
            raise BagError(f'refusing to overwrite {str(out)!r}: it does not look like a '
                           'sample scene (no v1.0-mini/scene.json and samples/)')
    staging = out.parent / f'.{out.name}.partial'
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    return staging


def make_sample_scene(out, *, frames: int = 8, sweeps: bool = False, width: int = FULL_WIDTH,
                      height: int = FULL_HEIGHT, seed: int = 0, scene_name: str = SCENE_NAME,
                      can_bus: bool = True, lidar_points: int = 2048, overwrite: bool = False,
                      progress: bool = False) -> SampleScene:
    """Write a synthetic nuScenes scene under ``out`` (see the module docstring).

    The folder is built in a hidden sibling and renamed at the end, so an interrupted run
    leaves no half-written dataroot.

    Args:
        out: dataroot to create (must not exist or be empty, unless ``overwrite``).
        frames: number of key frames (2 Hz); 8 = 4 s.
        sweeps: also write ~12 Hz camera sweeps (5 between consecutive key frames).
        width: image width, pixels (intrinsics scale with it).
        height: image height, pixels.
        seed: seed of tokens, textures and noise (same seed -> identical files).
        scene_name: 'scene-XXXX'; keep a name of the real split lists.
        can_bus: write can_bus/<scene>_pose.json, _route.json, _vehicle_monitor.json.
        lidar_points: approximate LIDAR_TOP points per key frame (32 rings).
        overwrite: replace an existing sample scene at ``out``.
        progress: show a tqdm bar over the images.

    Returns:
        a :class:`SampleScene` summary.

    Raises:
        BagError: on bad arguments or an existing, non-empty ``out``.
    """
    if frames < 1:
        raise BagError(f'frames must be >= 1, got {frames!r}')
    if width < 16 or height < 16:
        raise BagError(f'image size must be at least 16x16, got {width!r}x{height!r}')
    if not re.fullmatch(r'scene-\d{4}', scene_name):
        raise BagError(f'scene_name must look like scene-0103, got {scene_name!r}')
    out = Path(out)
    staging = _prepare_out(out, overwrite)
    try:
        images = _write_scene(staging, frames=frames, sweeps=sweeps, width=width,
                              height=height, seed=seed, scene_name=scene_name,
                              can_bus=can_bus, lidar_points=lidar_points, progress=progress)
        if out.exists():
            shutil.rmtree(out)
        staging.rename(out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return SampleScene(dataroot=out, version=VERSION, scene_name=scene_name,
                       scene_token=_token(seed, 'scene', scene_name), key_frames=frames,
                       sweeps_per_gap=SWEEPS_PER_GAP if sweeps else 0, width=width,
                       height=height, can_bus=can_bus, images=images)


def _write_scene(root: Path, *, frames, sweeps, width, height, seed, scene_name, can_bus,
                 lidar_points, progress) -> int:
    """Write every table and blob into ``root``; return the number of images."""
    last_key_s = (frames - 1) * KEY_FRAME_US / 1e6
    ego = EgoMotion(-1.5, last_key_s + 4.0)
    tables: dict[str, list] = {name: [] for name in TABLES}
    log_token = _static_tables(tables, root, seed)
    calib = _sensor_tables(tables, seed, width, height)
    sample_tokens, sample_times = _sample_tables(tables, seed, frames, scene_name, log_token)
    sd_rows = _sample_data_tables(tables, seed, calib, sample_tokens, sample_times, ego,
                                  sweeps=sweeps, width=width, height=height)
    lidar_clouds = _annotation_tables(tables, seed, sample_tokens, sample_times, ego,
                                      lidar_points)
    images = _write_blobs(root, seed, calib, sd_rows, lidar_clouds, ego, sweeps=sweeps,
                          width=width, height=height, progress=progress)
    if can_bus:
        _write_can_bus(root, scene_name, ego, sample_times)
    (root / VERSION).mkdir()
    for name in TABLES:
        with open(root / VERSION / f'{name}.json', 'w', encoding='utf-8') as f:
            json.dump(tables[name], f, indent=1)
    return images


def _static_tables(tables: dict, root: Path, seed: int) -> str:
    """Fill log, map (writing its mask), category, attribute, visibility; return the log token."""
    log_token = _token(seed, 'log')
    map_token = _token(seed, 'map')
    tables['log'].append({'token': log_token, 'logfile': LOGFILE, 'vehicle': LOGFILE[:4],
                          'date_captured': '2018-08-01', 'location': LOCATION})
    map_file = f'maps/{map_token}.png'
    tables['map'].append({'token': map_token, 'log_tokens': [log_token],
                          'category': 'semantic_prior', 'filename': map_file})
    (root / 'maps').mkdir(parents=True)
    mask = np.zeros((128, 128), np.uint8)
    mask[40:88, :] = 255
    Image.fromarray(mask).save(root / map_file)
    for name, (index, text) in sorted(CATEGORIES.items()):
        tables['category'].append({'token': _token(seed, 'category', name), 'name': name,
                                   'description': text, 'index': index})
    for name, text in ATTRIBUTES.items():
        tables['attribute'].append({'token': _token(seed, 'attribute', name), 'name': name,
                                    'description': text})
    for vis_token, level in VISIBILITIES:
        tables['visibility'].append({'token': vis_token, 'level': level,
                                     'description': f'visibility of whole object is {level}'})
    return log_token


def _sensor_tables(tables: dict, seed: int, width: int, height: int) -> dict:
    """Fill sensor and calibrated_sensor (intrinsics scaled to the image size).

    Returns:
        channel -> its calibrated_sensor record.
    """
    sx, sy = width / FULL_WIDTH, height / FULL_HEIGHT
    calib = {}
    for ch in CHANNELS:
        sensor_token = _token(seed, 'sensor', ch)
        modality = 'lidar' if ch == 'LIDAR_TOP' else 'camera'
        tables['sensor'].append({'token': sensor_token, 'channel': ch, 'modality': modality})
        if ch == 'LIDAR_TOP':
            rot, trans, k = rotation_z(math.radians(LIDAR_YAW_DEG)), LIDAR_TRANSLATION, []
        else:
            rig = RIGS[ch]
            rot, trans = camera_rotation(rig.yaw_deg), rig.translation
            k = [[rig.focal * sx, 0.0, rig.cx * sx], [0.0, rig.focal * sy, rig.cy * sy],
                 [0.0, 0.0, 1.0]]
        calib[ch] = {'token': _token(seed, 'calibrated_sensor', ch),
                     'sensor_token': sensor_token, 'translation': list(trans),
                     'rotation': matrix_to_quat(rot).tolist(), 'camera_intrinsic': k}
        tables['calibrated_sensor'].append(calib[ch])
    return calib


def _sample_tables(tables: dict, seed: int, frames: int, scene_name: str,
                   log_token: str) -> tuple:
    """Fill sample and scene; return (sample tokens, sample times in microseconds)."""
    scene_token = _token(seed, 'scene', scene_name)
    sample_tokens = [_token(seed, 'sample', i) for i in range(frames)]
    sample_times = [START_US + i * KEY_FRAME_US for i in range(frames)]
    for i, (s_tok, s_time) in enumerate(zip(sample_tokens, sample_times)):
        tables['sample'].append({'token': s_tok, 'timestamp': s_time,
                                 'prev': sample_tokens[i - 1] if i else '',
                                 'next': sample_tokens[i + 1] if i + 1 < frames else '',
                                 'scene_token': scene_token})
    tables['scene'].append({'token': scene_token, 'log_token': log_token, 'nbr_samples': frames,
                            'first_sample_token': sample_tokens[0],
                            'last_sample_token': sample_tokens[-1], 'name': scene_name,
                            'description': 'Synthetic sample scene, gentle left turn, '
                                           'dvgt2_ros make_sample_scene'})
    return sample_tokens, sample_times


def _capture_times(ch: str, sample_times: list, sweeps: bool) -> list:
    """Return a channel's captures as (timestamp us, sample index, is_key_frame), in time order.

    Cameras trigger at their rig offset from the LIDAR_TOP sample time; sweeps fill the gap
    after the previous key frame.
    """
    offset = 0 if ch == 'LIDAR_TOP' else RIGS[ch].offset_us
    rows = []
    for i in range(len(sample_times)):
        if sweeps and i > 0 and ch != 'LIDAR_TOP':
            prev_key = sample_times[i - 1] + offset
            for m in range(1, SWEEPS_PER_GAP + 1):
                rows.append((prev_key + m * SWEEP_US, i, False))
        rows.append((sample_times[i] + offset, i, True))
    return rows


def _sample_data_tables(tables: dict, seed: int, calib: dict, sample_tokens: list,
                        sample_times: list, ego: EgoMotion, *, sweeps: bool, width: int,
                        height: int) -> dict:
    """Fill sample_data and one ego_pose per sample_data.

    Returns:
        channel -> its sample_data records, in time order.
    """
    sd_rows = {}
    for ch in CHANNELS:
        rows = _capture_times(ch, sample_times, sweeps)
        tokens = [_token(seed, 'sample_data', ch, t) for t, _, _ in rows]
        lst = []
        for j, (t_us, i, key) in enumerate(rows):
            folder = 'samples' if key else 'sweeps'
            ext = 'pcd.bin' if ch == 'LIDAR_TOP' else 'jpg'
            is_cam = ch != 'LIDAR_TOP'
            rec = {'token': tokens[j], 'sample_token': sample_tokens[i],
                   'ego_pose_token': tokens[j], 'calibrated_sensor_token': calib[ch]['token'],
                   'timestamp': t_us, 'fileformat': 'jpg' if is_cam else 'pcd',
                   'is_key_frame': key, 'height': height if is_cam else 0,
                   'width': width if is_cam else 0,
                   'filename': f'{folder}/{ch}/{LOGFILE}__{ch}__{t_us}.{ext}',
                   'prev': tokens[j - 1] if j else '',
                   'next': tokens[j + 1] if j + 1 < len(rows) else ''}
            lst.append(rec)
        sd_rows[ch] = lst
    all_sd = sorted((r for lst in sd_rows.values() for r in lst),
                    key=lambda r: (r['timestamp'], r['token']))
    tables['sample_data'] = all_sd
    for rec in all_sd:
        x, y, yaw = ego.pose((rec['timestamp'] - START_US) / 1e6)
        tables['ego_pose'].append({'token': rec['ego_pose_token'], 'timestamp': rec['timestamp'],
                                   'rotation': yaw_to_quat(yaw).tolist(),
                                   'translation': [x, y, 0.0]})
    return sd_rows


def _annotation_tables(tables: dict, seed: int, sample_tokens: list, sample_times: list,
                       ego: EgoMotion, lidar_points: int) -> list:
    """Fill instance and sample_annotation (lidar point counts from the generated clouds).

    Returns:
        the LIDAR_TOP cloud of every key frame, [N, 5] float32 each.
    """
    frames = len(sample_tokens)
    cat_tok = {c['name']: c['token'] for c in tables['category']}
    attr_tok = {a['name']: a['token'] for a in tables['attribute']}
    rng = np.random.default_rng(seed + 1)
    box_poses = []  # per frame: list of ((x, y, z, yaw), size)
    for i in range(frames):
        t = (sample_times[i] - START_US) / 1e6
        box_poses.append([(_object_pose(obj, t, ego), obj.size) for obj in OBJECTS])
    lidar_counts = []
    lidar_clouds = []
    n_az = max(4, lidar_points // 32)
    for i in range(frames):
        cloud, counts = _lidar_points(rng, ego.pose((sample_times[i] - START_US) / 1e6),
                                      box_poses[i], n_az)
        lidar_clouds.append(cloud)
        lidar_counts.append(counts)
    for n, obj in enumerate(OBJECTS):
        inst_token = _token(seed, 'instance', obj.name)
        ann_tokens = [_token(seed, 'sample_annotation', obj.name, i) for i in range(frames)]
        tables['instance'].append({'token': inst_token, 'category_token': cat_tok[obj.category],
                                   'nbr_annotations': frames,
                                   'first_annotation_token': ann_tokens[0],
                                   'last_annotation_token': ann_tokens[-1]})
        for i in range(frames):
            (bx, by, bz, byaw), size = box_poses[i][n]
            tables['sample_annotation'].append({
                'token': ann_tokens[i], 'sample_token': sample_tokens[i],
                'instance_token': inst_token, 'visibility_token': '4',
                'attribute_tokens': [attr_tok[obj.attribute]],
                'translation': [bx, by, bz], 'size': list(size),
                'rotation': yaw_to_quat(byaw).tolist(),
                'prev': ann_tokens[i - 1] if i else '',
                'next': ann_tokens[i + 1] if i + 1 < frames else '',
                'num_lidar_pts': int(lidar_counts[i][n]), 'num_radar_pts': 0})
    return lidar_clouds


def _write_blobs(root: Path, seed: int, calib: dict, sd_rows: dict, lidar_clouds: list,
                 ego: EgoMotion, *, sweeps: bool, width: int, height: int,
                 progress: bool) -> int:
    """Write the LIDAR_TOP .pcd.bin files and render every camera JPEG; return the image count."""
    for ch in CHANNELS:
        for folder in ('samples', 'sweeps') if sweeps else ('samples',):
            if folder == 'sweeps' and ch == 'LIDAR_TOP':
                continue
            (root / folder / ch).mkdir(parents=True, exist_ok=True)
    for i, rec in enumerate(sd_rows['LIDAR_TOP']):
        lidar_clouds[i].tofile(root / rec['filename'])
    renderer = _Renderer(seed)
    cam_rows = [(ch, rec) for ch in NUSCENES_CAMERAS for rec in sd_rows[ch]]
    bar = tqdm(total=len(cam_rows), desc='images', unit='img', disable=not progress)
    with bar:
        for ch in NUSCENES_CAMERAS:
            cs = calib[ch]
            view = renderer.prepare(np.array(cs['camera_intrinsic']),
                                    quat_to_matrix(cs['rotation']), cs['translation'],
                                    width, height)
            for rec in sd_rows[ch]:
                x, y, yaw = ego.pose((rec['timestamp'] - START_US) / 1e6)
                noise_seed = int(_token(seed, 'noise', rec['token'])[:8], 16)
                img = renderer.render(view, (x, y), yaw, noise_seed)
                Image.fromarray(img).save(root / rec['filename'], 'JPEG', quality=90)
                bar.update(1)
    return len(cam_rows)


def _write_can_bus(root: Path, scene_name: str, ego: EgoMotion, sample_times) -> None:
    """Write the pose (50 Hz), route and vehicle_monitor (2 Hz) CAN files of the scene."""
    (root / 'can_bus').mkdir()
    t0 = sample_times[0] - 500_000
    t1 = sample_times[-1] + 600_000
    pose = []
    for utime in range(t0, t1 + 1, CAN_POSE_US):
        t = (utime - START_US) / 1e6
        x, y, yaw = ego.pose(t)
        v, w = float(ego.speed(t)), float(ego.yaw_rate(t))
        pose.append({'accel': [EgoMotion.ACCEL, v * w, GRAVITY],
                     'orientation': yaw_to_quat(yaw).tolist(),
                     'pos': [x, y, 0.0], 'rotation_rate': [0.0, 0.0, w], 'utime': utime,
                     'vel': [v, 0.0, 0.0]})
    route = []
    for t in np.arange(-1.0, (t1 - START_US) / 1e6 + 2.0, 0.5):
        x, y, _ = ego.pose(float(t))
        route.append([round(x, 3), round(y, 3)])
    monitor = []
    for utime in range(t0, t1 + 1, 500_000):
        t = (utime - START_US) / 1e6
        v, w = float(ego.speed(t)), float(ego.yaw_rate(t))
        monitor.append({'available_distance': 120, 'battery_level': 80, 'brake': 0,
                        'brake_switch': 1, 'gear_position': 7, 'left_signal': 0,
                        'rear_left_rpm': round(v / 0.3 * 60 / (2 * math.pi), 2),
                        'rear_right_rpm': round(v / 0.3 * 60 / (2 * math.pi), 2),
                        'right_signal': 0, 'steering': round(math.degrees(w) * 4.0, 2),
                        'steering_speed': 0, 'throttle': 40, 'utime': utime,
                        'vehicle_speed': round(v * 3.6, 3), 'yaw_rate': round(math.degrees(w), 3)})
    for kind, data in (('pose', pose), ('route', route), ('vehicle_monitor', monitor)):
        with open(root / 'can_bus' / f'{scene_name}_{kind}.json', 'w', encoding='utf-8') as f:
            json.dump(data, f)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``make_sample_scene``."""
    parser = argparse.ArgumentParser(
        prog='make_sample_scene',
        description='Write a small synthetic scene in the real nuScenes format (13 tables in '
                    'DIR/v1.0-mini, map mask, camera JPEGs, LIDAR_TOP .pcd.bin, CAN bus files) '
                    'that nuscenes-devkit loads and nuscenes_to_bag converts.',
        epilog='Example: make_sample_scene --out data/sample_nuscenes && nuscenes_to_bag '
               '--dataroot data/sample_nuscenes --version v1.0-mini --out data/bags')
    parser.add_argument('--out', required=True, type=Path, help='dataroot folder to create')
    parser.add_argument('--frames', type=int, default=8,
                        help='number of 2 Hz key frames (default: %(default)s = 4 s)')
    parser.add_argument('--sweeps', action='store_true',
                        help='also write the ~12 Hz camera sweeps (sweeps/ folder)')
    parser.add_argument('--width', type=int, default=FULL_WIDTH,
                        help='image width in pixels (default: %(default)s)')
    parser.add_argument('--height', type=int, default=FULL_HEIGHT,
                        help='image height in pixels (default: %(default)s)')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of tokens and textures (default: %(default)s)')
    parser.add_argument('--scene-name', default=SCENE_NAME,
                        help='scene name, scene-XXXX (default: %(default)s, in mini_val)')
    parser.add_argument('--no-can-bus', action='store_true',
                        help='do not write can_bus/ (a scene without CAN data)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace an existing sample scene in --out')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    return parser


def main(argv: Optional[list] = None) -> int:
    """Command-line entry point of ``make_sample_scene``; returns the exit code."""
    args = build_parser().parse_args(argv)

    def body() -> int:
        scene = make_sample_scene(args.out, frames=args.frames, sweeps=args.sweeps,
                                  width=args.width, height=args.height, seed=args.seed,
                                  scene_name=args.scene_name, can_bus=not args.no_can_bus,
                                  overwrite=args.overwrite, progress=not args.no_progress)
        print(f'wrote {scene.scene_name}: {scene.key_frames} key frames, {scene.images} images '
              f'({scene.width}x{scene.height}), CAN bus: {"yes" if scene.can_bus else "no"} '
              f'-> {scene.dataroot}')
        print(f'convert with: nuscenes_to_bag --dataroot {scene.dataroot} --version '
              f'{scene.version} --out <bag folder>')
        return 0

    return run_main('make_sample_scene', body)


if __name__ == '__main__':
    sys.exit(main())
