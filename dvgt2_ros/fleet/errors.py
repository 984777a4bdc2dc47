# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the fleet tools."""

from dvgt2_ros.errors import Dvgt2Error


class FleetError(Dvgt2Error):
    """A fleet run cannot start or go on: a bad option, cluster address, manifest or output."""
