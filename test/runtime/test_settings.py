# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""Settings: the YAML presets, defaults and validation (shared by the node and the runner)."""

from pathlib import Path

from dvgt2_ros.bag.topics import (NUSCENES_CAMERAS, nuscenes_image_topic, OPENSCENE_CAMERAS,
                                  openscene_image_topic)
from dvgt2_ros.runtime import RuntimeInputError
from dvgt2_ros.runtime.settings import (DECLARATIONS, load_params_yaml, settings_from_mapping)
import pytest

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize('name, cameras, topic', [
    ('nuscenes.yaml', NUSCENES_CAMERAS, nuscenes_image_topic),
    ('openscene.yaml', OPENSCENE_CAMERAS, openscene_image_topic)])
def test_presets_use_the_converter_topics_in_model_view_order(name, cameras, topic):
    values = load_params_yaml(CONFIG / name)
    assert set(values) <= set(DECLARATIONS)
    settings = settings_from_mapping(values)
    assert settings.camera_topics == tuple(topic(c) for c in cameras)
    assert settings.camera_transports == ('compressed',) * len(cameras)
    assert settings.model_rate_hz == 2.0 and settings.window == 4
    assert settings.odometry_topic == '/ego/odom' and settings.command_topic == '/ego/command'


def test_defaults_and_wildcard_sections(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    window: 3\n'
                    'dvgt2:\n  ros__parameters:\n    camera_topics: [a/image, b/compressed]\n')
    settings = settings_from_mapping(load_params_yaml(path))
    assert settings.window == 3 and settings.camera_transports == ('raw', 'compressed')
    assert settings.sync_slop == 0.1 and isinstance(settings.model_rate_hz, float)


@pytest.mark.parametrize('values, match', [
    ({'window': 0}, r'window must lie in \[1, 47\], got 0'),
    ({'window': 2.5}, r'window must be a int, got 2.5'),
    ({'device': 'gpu'}, "'gpu'"),
    ({'preset': 'huge'}, "'huge'"),
    ({'camera_topics': []}, 'at least one'),
    ({'camera_topics': ['a', 'a']}, 'duplicates'),
    ({'camera_topics': ['a'], 'camera_transports': ['raw', 'raw']}, 'one of raw/compressed'),
    ({'sync_slop': -1.0}, 'sync_slop'),
    ({'bogus': 1}, "unknown setting 'bogus'"),
])
def test_invalid_values_are_named(values, match):
    with pytest.raises(RuntimeInputError, match=match):
        settings_from_mapping(values)


def test_unreadable_parameter_files(tmp_path):
    with pytest.raises(RuntimeInputError, match='cannot read'):
        load_params_yaml(tmp_path / 'missing.yaml')
    (tmp_path / 'other.yaml').write_text('other_node:\n  ros__parameters: {a: 1}\n')
    with pytest.raises(RuntimeInputError, match="no ros__parameters for 'dvgt2'"):
        load_params_yaml(tmp_path / 'other.yaml')
