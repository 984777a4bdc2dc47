#!/usr/bin/env bash
# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
#
# The whole test suite from nothing: set up (venv, pinned installs, colcon build, the
# nuscenes-devkit venv), then pytest over test/ against the colcon install space.
# Extra arguments go to pytest (e.g. scripts/test.sh -k golden).
set -Eeuo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$ROOT/scripts/setup.sh" --with-devkit
# shellcheck disable=SC1091
source "$ROOT/scripts/env.sh"
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-61}
cd "$ROOT"
echo "==> [test] pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, golden: ${DVGT2_GOLDEN_DIR:-../shared/golden})"
# pytest exits non-zero on failures and with 5 when no test was collected
python -m pytest test -q -rs -p no:cacheprovider "$@"
