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
# The web viewer's browser test needs Debian's chromium (headless). Installed here when missing
# (CI runs as root on Debian 12); if it cannot be, that test fails under CI=true.
if ! command -v chromium >/dev/null 2>&1; then
  echo "==> [test] install chromium (apt-get) for the viewer's browser test"
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null 2>&1; then
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } >/dev/null \
      || echo "test.sh: could not install chromium; the browser test will fail under CI" >&2
  else
    echo "test.sh: chromium is missing and this is not root on Debian (apt-get install chromium);" \
      "the browser test is skipped (it fails under CI=true)" >&2
  fi
fi
echo "==> [test] pytest (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, golden: ${DVGT2_GOLDEN_DIR:-../shared/golden})"
# pytest exits non-zero on failures and with 5 when no test was collected
python -m pytest test -q -rs -p no:cacheprovider "$@"
