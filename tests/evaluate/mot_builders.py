"""Builder of tiny MOT sequences for the evaluation tests.

A plain module with a name unique in the tree (not a conftest), so the test files can import it directly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.common.motfile import MotRows


def mot_rows(boxes: Sequence[tuple[float, ...]], score: float | Sequence[float] = 1.0) -> MotRows:
    """MotRows from ``(frame, id, x1, y1, x2, y2)`` tuples (frames 1-based)."""
    data = np.asarray(boxes, np.float64).reshape(-1, 6)
    n = len(data)
    return MotRows(
        frame=data[:, 0].astype(np.int64),
        ids=data[:, 1].astype(np.int64),
        xywh=np.concatenate([data[:, 2:4], data[:, 4:6] - data[:, 2:4]], axis=1),
        score=np.broadcast_to(np.asarray(score, np.float64), (n,)).copy(),
        cls=np.full(n, -1, np.int64),
        visibility=np.full(n, -1.0),
    )
