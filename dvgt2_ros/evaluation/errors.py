# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the evaluation package."""

from dvgt2_ros.errors import Dvgt2Error


class EvaluationError(Dvgt2Error):
    """Inputs to a metric or to the evaluation command are inconsistent (the value is named)."""
