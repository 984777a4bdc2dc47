# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the training layer."""

from dvgt2_ros.errors import Dvgt2Error


class TrainingError(Dvgt2Error):
    """Training input that cannot be used (bag, checkpoint, setting); the message names it."""
