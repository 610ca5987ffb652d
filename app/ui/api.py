"""Small helpers of the page's JSON API shared by the review and tally routes: errors, ids, times, JPEG frames."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import cv2
import numpy as np
from flask import Response, jsonify

from app.errors import ConfigError


def bad(message: str, status: int = 400) -> tuple[Response, int]:
    """A JSON error ``{"error": message}`` with ``status``."""
    return jsonify({"error": message}), status


def jpeg(image: np.ndarray, max_width: int | None = None) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 BGR image, first shrunk to ``max_width`` pixels wide if it is wider."""
    if max_width is not None and image.shape[1] > max_width:
        height = max(1, round(image.shape[0] * max_width / image.shape[1]))
        image = cv2.resize(image, (max_width, height), interpolation=cv2.INTER_AREA)
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 88])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return data.tobytes()


def id_value(value: Any) -> int | None:
    """A video id, track id or frame from JSON: an integer, or a string of digits (video ids exceed 2**53), below
    2**63; None for anything else."""
    if isinstance(value, str) and value.isdigit() and len(value) <= 19:
        value = int(value)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < 2**63:
        return value
    return None


def time_arg(name: str, raw: str | None) -> datetime | None:
    """An ISO date-time query value as naive UTC (None when empty); ConfigError naming ``name`` otherwise."""
    if raw is None or raw == "":
        return None
    try:
        value = datetime.fromisoformat(raw)
    except ValueError:
        raise ConfigError(f"{name} must be an ISO date-time like 2024-05-01T08:00, got {raw!r}") from None
    if value.tzinfo is not None:
        value = value.astimezone(UTC).replace(tzinfo=None)
    return value
