# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""DVGT-2 in PyTorch: configuration, network, checkpoint loading and the streaming session.

Example::

    model = load_model(DVGT2Config.preset('dvgt2'), 'dvgt2.pt', device='cuda')
    stream = DVGT2Stream(model, StreamOptions(window=4, device='cuda', dtype='bfloat16'))
    result = stream.step(Frame(images=[front, front_right, ...], stamp_ns=t))
"""

from dvgt2_ros.model.config import config_from_official, DVGT2Config
from dvgt2_ros.model.dvgt2 import DVGT2
from dvgt2_ros.model.errors import ModelError
from dvgt2_ros.model.stream import DVGT2Stream, Frame, FrameResult, StreamOptions
from dvgt2_ros.model.weights import load_model

__all__ = ['DVGT2', 'DVGT2Config', 'DVGT2Stream', 'Frame', 'FrameResult', 'ModelError',
           'StreamOptions', 'config_from_official', 'load_model']
