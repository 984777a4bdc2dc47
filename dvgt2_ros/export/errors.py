# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The one exception type of the export package."""

from dvgt2_ros.errors import Dvgt2Error


class ExportError(Dvgt2Error):
    """A bad export request, a bad or mismatched ONNX file, or a missing runtime/provider.

    The message names the offending value (and, for a mismatch, both values).
    """
