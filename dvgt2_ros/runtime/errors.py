# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the runtime package."""

from dvgt2_ros.errors import Dvgt2Error


class RuntimeInputError(Dvgt2Error):
    """A camera message or setting cannot be used; the message names the topic and the value."""
