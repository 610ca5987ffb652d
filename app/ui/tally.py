"""The tally mode of ``traffic-job ui``: play a window of a stored video, press a key per vehicle crossing a line.

Routes (registered by :func:`app.ui.server.create_app`, behind its host check and token):

- ``GET /tally``: the page;
- ``GET /api/tally/videos``: stored videos (:func:`app.store.labels.has_stored_result`) with their camera's count
  lines and directions;
- ``GET /api/tally/frame/<video_id>/<frame>.jpg?line=<line_id>``: one frame of a stored video with the count line
  drawn on it (no path comes from the browser);
- ``POST /api/tally`` ``{video_id, line_id, start_frame, end_frame, directions, counts: {direction: {class: n}}}``:
  store the tally as ``manual_counts`` rows (source ``tally``), one per direction tallied and class of
  :data:`app.STORED_CLASS_NAMES` (a class not pressed is a count of 0), over ``[start_ts, end_ts)``: the video's
  recording time plus ``start_frame / fps`` and ``end_frame / fps``. The answer comes after the commit.
"""

from __future__ import annotations

import threading
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from flask import Blueprint, Response, abort, jsonify, render_template, request

from app import STORED_CLASS_NAMES
from app.analytics.zones import ROLES
from app.camera_file import zones_from_rows
from app.classify.crops import SEEK_GAP, resolve_video
from app.errors import VideoError
from app.store import audits, report_queries
from app.store import labels as label_store
from app.store.database import Database
from app.ui.api import bad, id_value, jpeg

FRAME_MAX_WIDTH = 960
LINE_BGR = (0, 215, 255)
"""Colour the tallied count line is drawn in on the frames (amber)."""
MAX_COUNT = 100_000
TALLY_KEYS: dict[str, str] = {"car": "c", "bus": "b", "truck": "t", "van": "v", "motorcycle": "m", "bicycle": "i"}
"""Keyboard shortcut of each class in tally mode (with Shift: the second direction when both are tallied)."""


class _Player:
    """One open video, read forward: a tally asks for increasing frames, so most requests only grab ahead."""

    def __init__(self) -> None:
        self.lock = threading.Lock()  # the server answers requests on several threads
        self.path: Path | None = None
        self.capture: cv2.VideoCapture | None = None
        self.position = 0  # index of the frame the next grab returns

    def frame(self, path: Path, index: int) -> np.ndarray | None:
        """Frame ``index`` (0-based) of ``path`` as (H, W, 3) uint8 BGR; None past the end of the video."""
        with self.lock:
            if self.capture is None or self.path != path:
                if self.capture is not None:
                    self.capture.release()
                self.capture, self.path, self.position = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG), path, 0
                if not self.capture.isOpened():
                    self.capture, self.path = None, None
                    raise VideoError(f"{path}: cannot open the video")
            if index < self.position or index - self.position > SEEK_GAP:
                self.capture.set(cv2.CAP_PROP_POS_FRAMES, index)
                self.position = int(self.capture.get(cv2.CAP_PROP_POS_FRAMES))
            while self.position < index and self.capture.grab():
                self.position += 1
            if self.position != index:
                return None
            ok, image = self.capture.read()
            if not ok:
                return None
            self.position += 1
            return image


def _checked_counts(body: dict[str, Any], directions: list[str]) -> dict[tuple[str, str], int] | str:
    """``{(direction, class): n}`` for every direction tallied and class, or the one-line reason it is refused."""
    counts = body.get("counts")
    if not isinstance(counts, dict) or not set(counts) <= set(directions):
        return "counts must be an object {direction: {class: vehicles}} over the directions tallied"
    out = {}
    for direction in directions:
        by_class = counts.get(direction, {})
        if not isinstance(by_class, dict) or not set(by_class) <= set(STORED_CLASS_NAMES):
            return f"counts[{direction!r}] must map classes ({', '.join(STORED_CLASS_NAMES)}) to vehicles"
        for cls in STORED_CLASS_NAMES:
            n = by_class.get(cls, 0)
            if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n <= MAX_COUNT:
                return f"counts[{direction!r}][{cls!r}] must be a whole number from 0 to {MAX_COUNT}"
            out[(direction, cls)] = n
    return out


def tally_blueprint(db: Database, user: str, videos_dir: Path | None, token: str) -> Blueprint:
    """The tally page and its API over ``db``."""
    blueprint = Blueprint("tally", __name__, static_folder=None)
    player = _Player()
    files: dict[int, Path] = {}  # video_id -> its file: a frame request then needs no database transaction
    drawn: dict[tuple[int, str, tuple[int, int]], np.ndarray] = {}  # (video_id, line_id, frame size) -> points

    def stored_video(video_id: int) -> dict[str, Any] | None:
        with db.transaction() as connection:
            found = label_store.video_rows(connection, [video_id])
            if not found:
                return None
            lines = report_queries.count_lines(connection, found[0]["camera_id"])
        return {**found[0], "lines": {row["line_id"]: list(row["directions"] or []) for row in lines}}

    def line_points(video_id: int, line_id: str, size: tuple[int, int]) -> np.ndarray:
        """(K, 2) int32 points of a count line of the video's camera in the pixels of ``size`` (width, height)."""
        key = (video_id, line_id, size)
        if key not in drawn:
            video = stored_video(video_id)
            if video is None or line_id not in video["lines"]:
                abort(404)
            with db.transaction() as connection:
                camera, rows = report_queries.camera_zones(connection, video["camera_id"])
            zones = zones_from_rows(video["camera_id"], (camera["width"], camera["height"]), rows) if camera else None
            line = next((z for z in zones.lines if z.id == line_id), None) if zones else None
            if line is None or zones is None:
                abort(404)
            scaled = zones.rescaled(*size).lines[zones.lines.index(line)]
            drawn[key] = np.round(np.asarray(scaled.points)).astype(np.int32)
        return drawn[key]

    @blueprint.get("/tally")
    def tally_page() -> str:
        return render_template("tally.html", token=token, labels=TALLY_KEYS, classes=list(STORED_CLASS_NAMES),
                               roles=ROLES, user=user)  # fmt: skip

    @blueprint.get("/api/tally/videos")
    def videos() -> Response:
        with db.transaction() as connection:
            rows = label_store.video_rows(connection)
            lines = report_queries.count_lines(connection)
        out = []
        for video in rows:
            out.append({
                "video_id": str(video["video_id"]), "camera_id": video["camera_id"], "name": Path(video["path"]).name,
                "recorded_at": video["recorded_at"].isoformat(sep=" ", timespec="seconds"),
                "fps": video["fps"], "frame_count": video["frame_count"],
                "lines": [{"line_id": row["line_id"], "directions": list(row["directions"] or [])}
                          for row in lines if row["camera_id"] == video["camera_id"]],
            })  # fmt: skip
        return jsonify({"videos": out})

    @blueprint.get("/api/tally/frame/<int:video_id>/<int:frame>.jpg")
    def frame(video_id: int, frame: int) -> Response:
        path = files.get(video_id)
        if path is None:
            video = stored_video(video_id)
            if video is None:
                abort(404)
            path = resolve_video(video["path"], video["size_bytes"], videos_dir)
            if path is None:
                abort(404)
            files[video_id] = path
        image = player.frame(path, frame)
        if image is None:
            abort(404)
        line_id = request.args.get("line")
        if line_id:
            points = line_points(video_id, line_id, (image.shape[1], image.shape[0]))
            cv2.polylines(image, [points], False, LINE_BGR, max(2, image.shape[1] // 320), cv2.LINE_AA)
        return Response(jpeg(image, FRAME_MAX_WIDTH), mimetype="image/jpeg")

    @blueprint.post("/api/tally")
    def save() -> Response | tuple[Response, int]:
        body = request.get_json(silent=True)
        if not isinstance(body, dict):
            return bad("the request body must be a JSON object")
        given = {k: id_value(body.get(k)) for k in ("video_id", "start_frame", "end_frame")}
        ids = {k: v for k, v in given.items() if v is not None}
        if len(ids) < len(given):
            return bad("video_id, start_frame and end_frame must be non-negative integers")
        video = stored_video(ids["video_id"])
        if video is None:
            return bad(f"no stored video {ids['video_id']}", 404)
        if not video["fps"] or not video["frame_count"]:
            return bad("this video has no frame rate or frame count stored: it cannot be tallied")
        if not ids["start_frame"] < ids["end_frame"] <= video["frame_count"]:
            return bad(f"the window must satisfy start_frame < end_frame <= {video['frame_count']}")
        line_id = body.get("line_id")
        if not isinstance(line_id, str) or line_id not in video["lines"]:
            return bad(f"line_id must be a count line of camera {video['camera_id']}: {', '.join(video['lines'])}")
        directions = body.get("directions")
        known = video["lines"][line_id]
        if not (isinstance(directions, list) and directions and len(set(directions)) == len(directions)
                and all(d in known for d in directions)):  # fmt: skip
            return bad(f"directions must be a non-empty list of the line's directions: {', '.join(known)}")
        counts = _checked_counts(body, directions)
        if isinstance(counts, str):
            return bad(counts)
        start, end = (video["recorded_at"] + timedelta(seconds=ids[k] / video["fps"])
                      for k in ("start_frame", "end_frame"))  # fmt: skip
        now = datetime.now(UTC).replace(tzinfo=None)
        with db.transaction() as connection:
            rows = audits.save_tally(connection, video["camera_id"], line_id, start, end, counts, now)
        return jsonify({"saved": rows, "camera_id": video["camera_id"], "line_id": line_id,
                        "start_ts": start.isoformat(sep=" "), "end_ts": end.isoformat(sep=" "),
                        "vehicles": sum(counts.values())})  # fmt: skip

    return blueprint
