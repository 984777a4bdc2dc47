# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the bag tools."""

from dvgt2_ros.errors import Dvgt2Error


class BagError(Dvgt2Error):
    """A dataset or bag cannot be read, converted or written; the message names file and field."""
