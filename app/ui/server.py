"""``traffic-job ui``: a local web page to label tracks and edit camera zones, served by Flask.

Why Flask: it is the most widely used and long-maintained small Python web framework (Pallets project), installs
from PyPI with a handful of pure-Python dependencies, ships a test client that exercises every route without a
socket, and its Werkzeug server is enough for one person on their own machine. No page loads anything from
outside: the HTML, CSS and JavaScript are files of this package.

Safe by construction:

- no path ever comes from the browser: crops are addressed by ``(video_id, track_id)`` and read from the video the
  database names (:func:`app.classify.crops.resolve_video`); camera files by a name matching
  :data:`app.camera_file.folder.CAMERA_NAME`, inside ``--zones`` only;
- writes go only to the database (``track_labels``; ``crossing_reviews`` and ``manual_counts`` from the review and
  tally pages, :mod:`app.ui.review`, :mod:`app.ui.tally`) and to ``--zones/<name>.yaml``;
- every state-changing request is a JSON ``POST`` carrying the per-run token (header ``X-Traffic-Job-Token``),
  which is only in the pages this server renders; requests whose ``Host`` is not the one served are refused (DNS
  rebinding: a name the attacker's DNS points here is never accepted; served on every interface, the address the
  request arrived at is); inputs are validated and a bad one gets a 400 with a one-line reason;
- camera files are read only through the strict YAML reader and written only after the validation of
  ``traffic-job zones validate`` accepts the very bytes written (:mod:`app.camera_file.round_trip`).

Example::

    app = create_app(UiConfig(Path("traffic.duckdb"), Path("zones"), videos_dir=None, user="ana"))
    app.run("127.0.0.1", 8765)
"""

from __future__ import annotations

import hmac
import ipaddress
import threading
from collections import OrderedDict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from flask import Flask, Response, abort, jsonify, render_template, request

from app import CLASS_NAMES, TRACK_LABELS
from app.analytics.zones import ROLES, CameraZones
from app.camera_file import camera_path, load_zones
from app.camera_file.round_trip import save_edit
from app.classify.crops import frames_at, letterbox, pick_points, resolve_video
from app.config import UiConfig
from app.errors import ConfigError, TrafficJobError
from app.store import labels as label_store
from app.store.database import Database
from app.ui.api import bad, id_value, jpeg
from app.ui.review import review_blueprint
from app.ui.tally import tally_blueprint

TOKEN_HEADER = "X-Traffic-Job-Token"
CROPS_PER_CARD = 3
CROP_PX = 160
PAGE_SIZE_MAX = 200
LABEL_KEYS = {"car": "c", "van": "v", "truck": "t", "bus": "b", "other": "o", "skip": "s"}
"""Keyboard shortcut of each label on the labelling page."""


class _CropCache:
    """JPEG crops of recently shown tracks, (video_id, track_id) -> list of JPEG bytes, least recently used out."""

    def __init__(self, capacity: int = 512) -> None:
        self.capacity = capacity
        self.items: OrderedDict[tuple[int, int], list[bytes]] = OrderedDict()
        self.lock = threading.Lock()  # the server answers requests on several threads

    def get(self, key: tuple[int, int]) -> list[bytes] | None:
        with self.lock:
            if key in self.items:
                self.items.move_to_end(key)
            return self.items.get(key)

    def put(self, key: tuple[int, int], crops: list[bytes]) -> None:
        with self.lock:
            self.items[key] = crops
            self.items.move_to_end(key)
            while len(self.items) > self.capacity:
                self.items.popitem(last=False)


def _int_arg(name: str, default: int, low: int, high: int) -> int:
    raw = request.args.get(name)
    if raw is None or raw == "":
        return default
    if not raw.isdigit() or not low <= int(raw) <= high:
        raise ConfigError(f"{name} must be a whole number from {low} to {high}, got {raw!r}")
    return int(raw)


def _arrival_address(host: str) -> bool:
    """Whether ``host`` (the request's Host without its port) is the IP address of the local end of the
    connection the request came on: the machine's own address, which no DNS name the page is tricked into
    opening can be (the Host of such a request is that name)."""
    sock = request.environ.get("werkzeug.socket")
    if sock is None:  # not served by werkzeug's own server (a test client)
        return False
    try:
        wanted = ipaddress.ip_address(host[1:-1] if host.startswith("[") and host.endswith("]") else host)
        local = ipaddress.ip_address(str(sock.getsockname()[0]).split("%", 1)[0])
    except (AttributeError, OSError, ValueError):
        return False
    mapped = getattr(local, "ipv4_mapped", None)
    return wanted in (local, mapped)


def _zones_content(zones: CameraZones) -> dict[str, Any]:
    """What the editor shows of a camera file's validated zones."""
    return {
        "camera": zones.camera,
        "frame_size": list(zones.frame_size),
        "anchor": zones.anchor,
        "lines": [
            {"id": z.id, "points": [list(p) for p in z.points], "directions": list(z.directions),
             "classes": None if z.classes is None else list(z.classes)}
            for z in zones.lines
        ],
        "polygons": [
            {"id": z.id, "points": [list(p) for p in z.points], "roles": list(z.roles),
             "classes": None if z.classes is None else list(z.classes)}
            for z in zones.polygons
        ],
        "calibration_points": [] if zones.calibration is None else [list(p) for p in zones.calibration.image_points],
    }  # fmt: skip


def _checked_content(payload: Any) -> dict[str, Any]:
    """The editable part of a save request, shape-checked (the camera-file validation checks the values)."""
    if not isinstance(payload, dict):
        raise ConfigError("the request body must be a JSON object")
    out: dict[str, Any] = {}
    size = payload.get("frame_size")
    if not (isinstance(size, list) and len(size) == 2):
        raise ConfigError("frame_size must be [width, height]")
    out["frame_size"] = size
    if payload.get("anchor") is not None:
        out["anchor"] = payload["anchor"]
    for key, fields in (("lines", ("id", "points", "directions")), ("polygons", ("id", "points", "roles"))):
        entries = payload.get(key, [])
        if not isinstance(entries, list) or len(entries) > 200:
            raise ConfigError(f"{key} must be a list of at most 200 entries")
        checked = []
        for i, entry in enumerate(entries):
            if not isinstance(entry, dict) or any(f not in entry for f in fields):
                raise ConfigError(f"{key}[{i}] must be an object with {', '.join(fields)}")
            points = entry["points"]
            if (
                not isinstance(points, list)
                or len(points) > 500
                or not all(isinstance(p, list) and len(p) == 2 for p in points)
            ):
                raise ConfigError(f"{key}[{i}].points must be a list of at most 500 [x, y] points")
            if not isinstance(entry["id"], str):
                raise ConfigError(f"{key}[{i}].id must be a string")
            for names in fields[2:] + ("classes",):
                value = entry.get(names)
                if value is not None and not (
                    isinstance(value, list) and len(value) <= 50 and all(isinstance(v, str) for v in value)
                ):
                    raise ConfigError(f"{key}[{i}].{names} must be a list of names")
            checked.append({f: entry.get(f) for f in (*fields, "classes")})
        out[key] = checked
    return out


def create_app(config: UiConfig) -> Flask:
    """The Flask application of the two pages and their JSON API."""
    app = Flask(__name__)
    app.config["MAX_CONTENT_LENGTH"] = 1 << 20
    db = Database(config.database)
    db.ensure_schema()
    zones_dir = Path(config.zones_dir)
    crops = _CropCache()
    for blueprint in (review_blueprint, tally_blueprint):
        app.register_blueprint(blueprint(db, config.user, config.videos_dir, config.token))

    @app.before_request
    def guard() -> tuple[Response, int] | None:
        host = request.host.rsplit(":", 1)[0] if not request.host.endswith("]") else request.host
        if host not in config.allowed_hosts and not (config.own_addresses and _arrival_address(host)):
            return bad(f"host {request.host!r} is not served here", 403)
        if request.method not in ("GET", "HEAD"):
            sent = request.headers.get(TOKEN_HEADER, "")
            if not hmac.compare_digest(sent.encode(), config.token.encode()):
                return bad("missing or wrong token: reload the page", 403)
            if not request.is_json:
                return bad("the request body must be JSON (Content-Type: application/json)", 415)
            try:
                request.get_json(silent=True)  # parsed once here (Flask keeps it), so no route meets a RecursionError
            except RecursionError:
                return bad("the request body is nested too deeply")
        return None

    @app.errorhandler(TrafficJobError)
    def user_error(exc: TrafficJobError) -> tuple[Response, int]:
        return bad(str(exc))

    @app.after_request
    def headers(response: Response) -> Response:
        response.headers["Content-Security-Policy"] = (
            "default-src 'self'; img-src 'self' data:; style-src 'self'; script-src 'self'; connect-src 'self'"
        )
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        return response

    def page(name: str) -> str:
        return render_template(
            name, token=config.token, labels=LABEL_KEYS, classes=CLASS_NAMES, roles=ROLES, user=config.user
        )

    @app.get("/")
    def labels_page() -> str:
        return page("labels.html")

    @app.get("/zones")
    def zones_page() -> str:
        return page("zones.html")

    @app.get("/api/filters")
    def filters() -> Response:
        with db.transaction() as connection:
            return jsonify(label_store.filter_options(connection))

    @app.get("/api/tracks")
    def tracks() -> Response:
        args = {k: request.args.get(k) or None for k in ("camera", "class", "line")}
        labelled = request.args.get("labelled") or "all"
        if labelled not in label_store.LABEL_FILTERS:
            raise ConfigError(f"labelled must be one of {', '.join(label_store.LABEL_FILTERS)}")
        offset = _int_arg("offset", 0, 0, 10**9)
        limit = _int_arg("limit", 24, 1, PAGE_SIZE_MAX)
        with db.transaction() as connection:
            total, cards = label_store.track_cards(
                connection, args["camera"], args["class"], args["line"], labelled, offset, limit
            )
        for card in cards:
            for key in ("first_ts", "last_ts"):
                card[key] = card[key].isoformat(sep=" ", timespec="seconds") if card[key] else None
            card["mean_conf"] = None if card["mean_conf"] is None else round(float(card["mean_conf"]), 3)
            card["video_id"] = str(card["video_id"])  # 64-bit: past what a JavaScript number holds exactly
        return jsonify({"total": total, "offset": offset, "cards": cards})

    def track_jpegs(video_id: int, track_id: int) -> list[bytes]:
        key = (video_id, track_id)
        cached = crops.get(key)
        if cached is not None:
            return cached
        with db.transaction() as connection:
            boxes = label_store.track_boxes(connection, video_id, track_id)
            video = label_store.video_rows(connection, [video_id])
        if boxes is None or not video:
            abort(404)
        path = resolve_video(boxes.path, boxes.size_bytes, config.videos_dir)
        if path is None:
            abort(404)
        frame_size = (video[0]["width"], video[0]["height"])
        rows = pick_points(boxes.xyxy, boxes.conf, CROPS_PER_CARD, frame_size)
        images = dict(frames_at(path, boxes.frame[rows]))
        jpegs = [jpeg(letterbox(images[f], boxes.xyxy[r], CROP_PX, 0.15)) for r, f in zip(rows, boxes.frame[rows])
                 if f in images]  # fmt: skip
        crops.put(key, jpegs)
        return jpegs

    @app.get("/api/crop/<int:video_id>/<int:track_id>/<int:index>.jpg")
    def crop(video_id: int, track_id: int, index: int) -> Response:
        jpegs = track_jpegs(video_id, track_id)
        if index >= len(jpegs):
            abort(404)
        return Response(jpegs[index], mimetype="image/jpeg", headers={"Cache-Control": "private, max-age=3600"})

    @app.post("/api/labels")
    def set_label() -> Response | tuple[Response, int]:
        body = request.get_json(silent=True)
        if not isinstance(body, dict):
            return bad("the request body must be a JSON object")
        video_id, track_id, label = id_value(body.get("video_id")), id_value(body.get("track_id")), body.get("label")
        if video_id is None or track_id is None:
            return bad("video_id and track_id must be non-negative integers (or strings of digits)")
        if label not in TRACK_LABELS:
            return bad(f"label must be one of {', '.join(TRACK_LABELS)}")
        now = datetime.now(UTC).replace(tzinfo=None)
        with db.transaction() as connection:
            found = label_store.set_label(connection, video_id, track_id, label, config.user, now)
        if not found:
            return bad(f"no stored track {track_id} in video {video_id}", 404)
        return jsonify({"video_id": video_id, "track_id": track_id, "label": label})

    @app.get("/api/videos/missing")
    def missing_videos() -> Response:
        with db.transaction() as connection:  # imported tracks have no video to find
            stored = [v for v in label_store.video_rows(connection) if v["start_source"] != "import"]
        missing = [v["path"] for v in stored if resolve_video(v["path"], v["size_bytes"], config.videos_dir) is None]
        folder = None if config.videos_dir is None else str(config.videos_dir)
        return jsonify({"missing": len(missing), "stored": len(stored), "examples": missing[:3], "videos_dir": folder})

    @app.get("/api/cameras")
    def cameras() -> Response:
        names = sorted(p.stem for p in zones_dir.glob("*.yaml") if p.is_file() and camera_path_ok(p.stem))
        with db.transaction() as connection:
            stored = sorted({v["camera_id"] for v in label_store.video_rows(connection)})
        return jsonify({"files": names, "cameras_without_file": [c for c in stored if c not in names]})

    def camera_path_ok(name: str) -> bool:
        try:
            camera_path(zones_dir, name)
        except ConfigError:
            return False
        return True

    @app.get("/api/zones/<name>")
    def read_zones(name: str) -> Response | tuple[Response, int]:
        path = camera_path(zones_dir, name)
        if not path.is_file():
            return jsonify({"name": name, "exists": False, "camera": name})
        try:
            content = _zones_content(load_zones(path))
        except ConfigError as exc:
            return jsonify({"name": name, "exists": True, "invalid": str(exc)})
        return jsonify({"name": name, "exists": True, **content})

    @app.post("/api/zones/<name>")
    def save_zones(name: str) -> Response | tuple[Response, int]:
        path = camera_path(zones_dir, name)
        content = _checked_content(request.get_json(silent=True))
        zones, saved = save_edit(path, content, camera=name)
        return jsonify({"name": name, "saved": saved, "lines": len(zones.lines), "polygons": len(zones.polygons)})

    @app.get("/api/frame/<name>.jpg")
    def camera_frame(name: str) -> Response:
        path = camera_path(zones_dir, name)
        camera = name
        if path.is_file():
            try:
                camera = load_zones(path).camera
            except ConfigError:
                pass
        with db.transaction() as connection:
            videos = [v for v in label_store.video_rows(connection) if v["camera_id"] == camera]
        for video in reversed(videos):
            file = resolve_video(video["path"], video["size_bytes"], config.videos_dir)
            if file is None:
                continue
            for _, image in frames_at(file, np.array([video["frame_count"] // 2])):
                return Response(jpeg(image), mimetype="image/jpeg")
        abort(404)

    return app
