# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the viewer package."""

from dvgt2_ros.errors import Dvgt2Error


class ViewerError(Dvgt2Error):
    """A results bag, a source bag or an option the viewer cannot use; the value is named."""
