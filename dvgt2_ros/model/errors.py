# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the model package."""

from dvgt2_ros.errors import Dvgt2Error


class ModelError(Dvgt2Error):
    """Bad model input, configuration or checkpoint; the message names the offending value."""
