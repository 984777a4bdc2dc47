# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the bag tools."""


class BagError(Exception):
    """A dataset or bag cannot be read, converted or written; the message names file and field."""
