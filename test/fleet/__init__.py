# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""The fleet tests: a package, so that the one local Ray of conftest.py ends with them.

Without this file pytest treats ``scope='package'`` as the whole session, and Ray's threads and
servers would stay up under every later test (a later fork, e.g. flake8's worker pool, then
crashes in the child).
"""
