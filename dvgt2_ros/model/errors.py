# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the model package."""


class ModelError(Exception):
    """Bad model input, configuration or checkpoint; the message names the offending value."""
