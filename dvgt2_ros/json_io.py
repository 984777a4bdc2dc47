# Copyright 2026 The dvgt2_ros Authors
# SPDX-License-Identifier: Apache-2.0
"""JSON for everything the package writes: numpy made plain, one NaN policy, atomic files.

NaN policy: JSON has no NaN or infinity (Python's `json` writes the non-standard tokens `NaN`
and `Infinity`, which strict readers reject). Every non-finite float becomes `null` by default
(`non_finite='null'`: "no value", e.g. a metric with nothing to score); `non_finite='error'`
raises instead, for records in which a NaN can only be a bug or bad input.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

from dvgt2_ros.errors import Dvgt2Error
import numpy as np

NON_FINITE_POLICIES = ('null', 'error')


def plain(value: Any, non_finite: str = 'null') -> Any:
    """Return `value` as plain JSON types: numpy scalars and arrays, tuples, paths made plain.

    Args:
        value: nested mappings / sequences / numpy values / paths / scalars.
        non_finite: 'null' (NaN and +-inf become None) or 'error' (raise).

    Returns:
        The same structure made of dict, list, str, int, float, bool and None.

    Raises:
        Dvgt2Error: a non-finite float with `non_finite='error'` (its path in the structure is
            named), or an unknown policy.
    """
    if non_finite not in NON_FINITE_POLICIES:
        raise Dvgt2Error(f'non_finite must be one of {NON_FINITE_POLICIES}, got {non_finite!r}')
    return _plain(value, non_finite, '$')


def _plain(value: Any, non_finite: str, where: str) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v, non_finite, f'{where}.{k}') for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, non_finite, f'{where}[{i}]') for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), non_finite, where)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        if non_finite == 'error':
            raise Dvgt2Error(f'non-finite number {value!r} at {where}')
        return None
    return value


def dumps(value: Any, non_finite: str = 'null', **kwargs) -> str:
    """`json.dumps` of `plain(value)`; strict JSON (no NaN tokens) whatever the input."""
    return json.dumps(plain(value, non_finite), allow_nan=False, **kwargs)


def write_json(path: str | Path, value: Any, non_finite: str = 'null', **kwargs) -> Path:
    """Write `value` as JSON atomically: a temporary file beside `path`, then a rename.

    Readers never see a half-written file, also when the writer is killed.

    Returns:
        The path written.
    """
    path = Path(path)
    kwargs.setdefault('indent', 2)
    text = dumps(value, non_finite, **kwargs) + '\n'
    tmp = path.with_name(f'.{path.name}.{os.getpid()}.tmp')
    try:
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
