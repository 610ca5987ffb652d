"""Class ids as the class-name column every table stores (``track_points``, ``tracks`` and the event tables)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from app import STORED_CLASS_NAMES, UNKNOWN_CLASS

_CLASS_DICTIONARY = pa.array([*STORED_CLASS_NAMES, UNKNOWN_CLASS], pa.string())


def class_names(cls: np.ndarray) -> pa.Array:
    """(N,) class ids -> (N,) class names (:data:`app.STORED_CLASS_NAMES`), ``'unknown'`` for any other id."""
    ids = np.asarray(cls, np.int64)
    known = (ids >= 0) & (ids < len(STORED_CLASS_NAMES))
    indices = pa.array(np.where(known, ids, len(STORED_CLASS_NAMES)).astype(np.int32))
    return pa.DictionaryArray.from_arrays(indices, _CLASS_DICTIONARY).cast(pa.string())
