"""The crossing-review page of ``traffic-job ui``: a grid of counted crossings, one decision per key.

Routes (registered by :func:`app.ui.server.create_app`, behind its host check and token):

- ``GET /review``: the page;
- ``GET /api/review/filters``: cameras, lines and classes that have crossings;
- ``GET /api/review/crossings?camera=&line=&class=&from=&to=&reviewed=&offset=&limit=``: one page of crossings,
  heavy classes first (``from``/``to``: ISO date-times, UTC);
- ``GET /api/review/crop/<video_id>/<track_id>/<frame>.jpg``: the track's box at the crossing frame, cut from the
  stored video (no path comes from the browser);
- ``POST /api/review`` ``{video_id, track_id, line_id, frame, first_frame, last_frame, decision, class?,
  shown_verdict?, shown_class?}``: store a decision (``class``: the new class of a ``reclass``; ``shown_*``: for a
  ``confirm``, the track's verdict and the class the page showed); the answer comes only after the transaction
  committed, so what the page shows as saved is on disk. A crossing whose track no longer spans
  ``first_frame..last_frame`` (re-detected since the page loaded), or a ``confirm`` of a vehicle decided on since
  the page showed it (in another tab), gets 409.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from flask import Blueprint, Response, abort, jsonify, render_template, request

from app import STORED_CLASS_NAMES
from app.analytics.zones import ROLES
from app.classify.crops import frames_at, letterbox, resolve_video
from app.errors import ConfigError
from app.store import labels as label_store
from app.store import reviews as review_store
from app.store.database import Database
from app.ui.api import bad, id_value, jpeg, time_arg

CROP_PX = 200
CROP_MARGIN = 0.35
PAGE_SIZE_MAX = 200
REVIEW_KEYS: dict[str, str] = {
    "confirm": "y", "car": "c", "bus": "b", "truck": "t", "van": "v", "motorcycle": "m", "bicycle": "i",
    "not_vehicle": "x", "duplicate": "d",
}  # fmt: skip
"""Keyboard shortcut of each decision (a class name: re-class the crossing to it)."""


def _page_args() -> tuple[int, int]:
    values = []
    for name, default, high in (("offset", 0, 10**9), ("limit", 24, PAGE_SIZE_MAX)):
        raw = request.args.get(name) or str(default)
        if not raw.isdigit() or not (0 if name == "offset" else 1) <= int(raw) <= high:
            raise ConfigError(f"{name} must be a whole number up to {high}, got {raw!r}")
        values.append(int(raw))
    return values[0], values[1]


def _card_json(card: dict[str, Any]) -> dict[str, Any]:
    card["ts"] = card["ts"].isoformat(sep=" ", timespec="milliseconds")
    card["video_id"] = str(card["video_id"])  # 64-bit: past what a JavaScript number holds exactly
    return card


def review_blueprint(db: Database, user: str, videos_dir: Path | None, token: str) -> Blueprint:
    """The review page and its API over ``db``; decisions are stored as made by ``user``."""
    blueprint = Blueprint("review", __name__, static_folder=None)

    @blueprint.get("/review")
    def review_page() -> str:
        return render_template("review.html", token=token, labels=REVIEW_KEYS, classes=list(STORED_CLASS_NAMES),
                               roles=ROLES, user=user, heavy=review_store.HEAVY_CLASSES)  # fmt: skip

    @blueprint.get("/api/review/filters")
    def filters() -> Response:
        with db.transaction() as connection:
            return jsonify(review_store.review_filters(connection))

    @blueprint.get("/api/review/crossings")
    def crossings() -> Response:
        args = {k: request.args.get(k) or None for k in ("camera", "line", "class")}
        reviewed = request.args.get("reviewed") or "all"
        if reviewed not in review_store.REVIEW_FILTERS:
            raise ConfigError(f"reviewed must be one of {', '.join(review_store.REVIEW_FILTERS)}")
        start, end = time_arg("from", request.args.get("from")), time_arg("to", request.args.get("to"))
        offset, limit = _page_args()
        with db.transaction() as connection:
            total, cards = review_store.crossing_cards(
                connection, args["camera"], args["line"], args["class"], start, end, reviewed, offset, limit
            )
        return jsonify({"total": total, "offset": offset, "cards": [_card_json(c) for c in cards]})

    @blueprint.get("/api/review/crop/<int:video_id>/<int:track_id>/<int:frame>.jpg")
    def crop(video_id: int, track_id: int, frame: int) -> Response:
        with db.transaction() as connection:
            boxes = label_store.track_boxes(connection, video_id, track_id)
        if boxes is None:
            abort(404)
        path = resolve_video(boxes.path, boxes.size_bytes, videos_dir)
        if path is None:
            abort(404)
        nearest = int(np.argmin(np.abs(boxes.frame - frame)))  # the crossing lies between two stored points
        for _, image in frames_at(path, np.array([frame])):
            data = jpeg(letterbox(image, boxes.xyxy[nearest], CROP_PX, CROP_MARGIN))
            return Response(data, mimetype="image/jpeg", headers={"Cache-Control": "private, max-age=3600"})
        abort(404)

    @blueprint.post("/api/review")
    def decide() -> Response | tuple[Response, int]:
        body = request.get_json(silent=True)
        if not isinstance(body, dict):
            return bad("the request body must be a JSON object")
        given = {k: id_value(body.get(k)) for k in ("video_id", "track_id", "frame", "first_frame", "last_frame")}
        ids = {k: v for k, v in given.items() if v is not None}
        if len(ids) < len(given):
            return bad("video_id, track_id, frame, first_frame and last_frame must be non-negative integers")
        line_id, decision, cls = body.get("line_id"), body.get("decision"), body.get("class")
        if not isinstance(line_id, str) or not line_id:
            return bad("line_id must be a line id")
        if decision not in review_store.DECISIONS:
            return bad(f"decision must be one of {', '.join(review_store.DECISIONS)}")
        if decision == "reclass" and cls not in STORED_CLASS_NAMES:
            return bad(f"class must be one of {', '.join(STORED_CLASS_NAMES)}")
        shown = None
        if decision == "confirm" and "shown_class" in body:
            shown_verdict, shown_class = body.get("shown_verdict"), body.get("shown_class")
            if not all(v is None or isinstance(v, str) for v in (shown_verdict, shown_class)):
                return bad("shown_verdict and shown_class must be text or null")
            shown = (shown_verdict, shown_class)
        crossing = (ids["video_id"], ids["track_id"], line_id, ids["frame"])
        now = datetime.now(UTC).replace(tzinfo=None)
        try:
            with db.transaction() as connection:
                stored = review_store.set_review(
                    connection, crossing, (ids["first_frame"], ids["last_frame"]), decision, cls, user, now, shown
                )
        except review_store.ReviewChanged as changed:
            return bad(str(changed), 409)
        if stored is None:
            return bad("this crossing or its track changed since the page loaded (re-detected?): reload", 409)
        return jsonify({"saved": True, "video_id": str(ids["video_id"]), "track_id": ids["track_id"],
                        "line_id": line_id, "frame": ids["frame"], **stored})  # fmt: skip

    return blueprint
