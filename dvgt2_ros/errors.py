# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The root of the package's exception types: every sub-package's error derives from it.

A `Dvgt2Error` always means bad input (a value, a file, a setting, a checkpoint) and its message
names the offending value; `dvgt2_ros.cli` turns it into a one-line error and exit code 2. Any
other exception escaping an executable is an internal failure (exit code 1).
"""


class Dvgt2Error(Exception):
    """Bad input to the package; the message names the offending value."""


class GeometryError(Dvgt2Error, ValueError):
    """A rotation, quaternion or transform that is not what it claims to be."""
