"""Malformed job files, camera (zones) files and paths, end to end through the CLI: each gives one line on
stderr naming the file and the field, exit code 2, and writes nothing (no database file, not even its folder;
an existing database keeps its bytes). tests/test_config.py covers the loader in-process."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import yaml
from rel_support import ForkedCli, run_cli

BASE_JOB = {
    "input": {"folders": '["videos"]'},
    "output": {"database": '"out/traffic.duckdb"', "zones": '"zones"'},
    "detector": {"detections_dir": '"det"'},
}
"""A good job file (relative paths resolve against its folder); each case below breaks one thing in it."""

# (id, section, key, TOML value or None to drop the key, expected field, expected words)
JOB_CASES = [
    ("n_init-zero", "tracker", "n_init", "0", "tracker.n_init", "must be > 0"),
    ("n_init-text", "tracker", "n_init", '"six"', "tracker.n_init", "expected an integer"),
    ("n_init-float", "tracker", "n_init", "2.5", "tracker.n_init", "expected an integer"),
    ("kf-unknown", "tracker", "kf", '"xyz"', "tracker.kf", "must be one of"),
    ("iou-range", "tracker", "max_iou_distance", "1.5", "tracker.max_iou_distance", "between 0 and 1"),
    ("z-negative", "tracker", "appearance_weight_z", "-0.1", "tracker.appearance_weight_z", "between 0 and 1"),
    ("reid-unknown", "tracker", "reid", '"resnet50"', "tracker.reid", "must be none, cnn, resnet36"),
    ("tracker-unknown-key", "tracker", "surprise", "1", "tracker.surprise", "unknown key"),
    ("reid-weights-missing", "tracker", "reid_weights", '"nope.pt"', "tracker.reid_weights", "not found"),
    ("fps-negative", "video", "sample_fps", "-5", "video.sample_fps", "must be > 0"),
    ("fps-zero", "video", "sample_fps", "0", "video.sample_fps", "must be > 0"),
    ("fps-text", "video", "sample_fps", '"fast"', "video.sample_fps", "expected a number"),
    ("keep-partial-text", "video", "keep_partial", '"yes"', "video.keep_partial", "expected true or false"),
    ("conf-range", "detector", "conf_threshold", "2", "detector.conf_threshold", "between 0 and 1"),
    ("img-size", "detector", "img_size", "650", "detector.img_size", "multiple of 32"),
    ("backend", "detector", "backend", '"tensorrt"', "detector.backend", "must be one of"),
    ("batch-zero", "detector", "batch_size", "0", "detector.batch_size", "must be > 0"),
    ("weights-number", "detector", "weights", "5", "detector.weights", "expected a path"),
    ("weights-missing", "detector", "weights", '"missing.pt"', "detector.weights", "not found"),
    ("weights-garbage", "detector", "weights", '"garbage.pt"', "detector.weights", "garbage.pt"),  # see _job_text
    ("classifier-garbage", "classifier", "type_classifier", '"garbage.pt"', "classifier.type_classifier", "garbage.pt"),
    (
        "classifier-text",
        "classifier",
        "type_classifier",
        '"zones/cam1.yaml"',
        "classifier.type_classifier",
        "cam1.yaml",
    ),
    ("patterns-outside", "input", "patterns", '["../../*"]', "input.patterns", "inside the input folders"),
    ("n_init-huge", "tracker", "n_init", "1000000000000", "tracker.n_init", "at most 1000 hits"),
    ("confirm-huge", "tracker", "confirm_s", "1e9", "tracker.confirm_s", "at most 60 seconds"),
    ("min-below-low", "tracker", "min_conf", "0.05", "tracker.min_conf", "low_conf must be at most min_conf"),
    ("detections-missing", "detector", "detections_dir", '"nope"', "detector.detections_dir", "not found"),
    ("no-detector", "detector", "detections_dir", None, "detector", "neither weights nor detections_dir"),
    ("interval-zero", "analytics", "flow_interval_min", "0", "analytics.flow_interval_min", "must be > 0"),
    ("dwell-negative", "analytics", "dwell_dropout_s", "-1", "analytics.dwell_dropout_s", "must be >= 0"),
    ("folders-text", "input", "folders", '"videos"', "input.folders", "expected a list"),
    ("folders-missing", "input", "folders", '["nope"]', "input.folders[0]", "not found"),
    ("patterns-empty", "input", "patterns", "[]", "input.patterns", "at least one pattern"),
    ("patterns-number", "input", "patterns", "[1]", "input.patterns[0]", "expected a string"),
    ("pattern-regex", "input", "camera_pattern", '"(unclosed"', "input.camera_pattern", "not a valid regular"),
    ("pattern-groups", "input", "camera_pattern", '"^cam"', "input.camera_pattern", "named group"),
    ("recursive-text", "input", "recursive", '"yes"', "input.recursive", "expected true or false"),
    ("zones-missing", "output", "zones", '"nope"', "output.zones", "does not exist"),
    ("lock-negative", "output", "lock_timeout_s", "-3", "output.lock_timeout_s", "must be >= 0"),
    ("lock-text", "output", "lock_timeout_s", '"long"', "output.lock_timeout_s", "expected a number"),
    ("output-unknown-key", "output", "db", '"x.duckdb"', "output.db", "unknown key"),
    ("database-is-folder", "output", "database", '"videos"', "output.database", "is a folder"),
    ("unknown-section", "surprise", "x", "1", "[surprise]", "unknown section"),
]

# (id, raw job file text, expected field, expected words): files that are not a job file at all
JOB_TEXTS = [
    ("not-toml", "this is = = not toml\n", "", "not valid TOML"),
    ("section-not-table", "tracker = 5\n", "[tracker]", "expected a table"),
]


def _zone_cases(good: dict) -> list[tuple[str, object, str, str]]:
    """(id, camera file content, expected field, expected words), each breaking one thing of ``good``."""

    def changed(edit):
        data = yaml.safe_load(yaml.safe_dump(good))
        edit(data)
        return data

    bowtie = [[100, 100], [200, 200], [200, 100], [100, 200]]
    return [
        ("not-yaml", "camera: [unclosed\n", "", "not valid YAML"),
        ("not-a-mapping", ["just", "a", "list"], "", "must be a mapping"),
        ("frame-size-missing", changed(lambda d: d.pop("frame_size")), "frame_size", "missing"),
        ("frame-size-text", changed(lambda d: d.update(frame_size="big")), "frame_size", "[width, height]"),
        ("frame-size-negative", changed(lambda d: d.update(frame_size=[-640, 360])), "frame_size", "positive"),
        ("anchor-unknown", changed(lambda d: d.update(anchor="roof")), "anchor", "unknown anchor"),
        ("unknown-key", changed(lambda d: d.update(colour="red")), "colour", "unknown key"),
        ("camera-mismatch", changed(lambda d: d.update(camera="other")), "camera", "named for camera"),
        ("line-one-point", changed(lambda d: d["lines"][0].update(points=[[10, 10]])), "lines[0].points", "at least"),
        (
            "line-outside",
            changed(lambda d: d["lines"][0].update(points=[[10, 10], [5000, 10]])),
            "lines[0].points",
            "outside the frame",
        ),
        (
            "line-point-text",
            changed(lambda d: d["lines"][0].update(points=[["a", 1], [10, 10]])),
            "lines[0].points[0]",
            "two finite numbers",
        ),
        (
            "directions-one",
            changed(lambda d: d["lines"][0].update(directions=["east"])),
            "lines[0].directions",
            "two names",
        ),
        (
            "class-unknown",
            changed(lambda d: d["lines"][0].update(classes=["car", "tank"])),
            "lines[0].classes[1]",
            "unknown",
        ),
        (
            "polygon-bowtie",
            changed(lambda d: d["polygons"][0].update(points=bowtie)),
            "polygons[0].points",
            "self-intersecting",
        ),
        (
            "polygon-two-points",
            changed(lambda d: d["polygons"][0].update(points=[[1, 1], [50, 50]])),
            "polygons[0].points",
            "at least",
        ),
        (
            "duplicate-id",
            changed(lambda d: d["polygons"][1].update(id=d["polygons"][0]["id"])),
            "polygons[1].id",
            "duplicate id",
        ),
        ("lines-not-list", changed(lambda d: d.update(lines="count_line")), "lines", "must be a list"),
        ("alias-bomb", _alias_bomb(good), "line 2", "aliases"),
        ("duplicate-key", yaml.safe_dump(good) + "camera: other\n", "line", "is given twice"),
        ("frame-size-huge", changed(lambda d: d.update(frame_size=[10**20, 360])), "frame_size", "at most"),
        ("binary", b"\x00\x01\x02camera\xff\xfe", "", "not a UTF-8 text file"),
        ("latin-1", "camera: caméra\n".encode("latin-1"), "", "not a UTF-8 text file"),
        ("deeply-nested", "camera: cam1\nname: " + "[" * 5000 + "]" * 5000 + "\n", "line 2", "nested more than"),
    ]


def _alias_bomb(good: dict) -> str:
    """The kind of 449-byte file whose ``name`` expands to 9**9 items (it hung ``process`` before)."""
    levels = ["&a0 [x, x, x, x, x, x, x, x, x]"] + [
        f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)
    ]
    rest = yaml.safe_dump({k: v for k, v in good.items() if k not in ("camera", "name")})
    return f"camera: {good['camera']}\nname: [{', '.join(levels)}]\n{rest}"


@pytest.fixture(scope="module")
def forked_cli() -> ForkedCli:
    return ForkedCli()


@pytest.fixture(scope="module")
def good_zones(archive) -> dict:
    return yaml.safe_load((archive.zones / "cam1.yaml").read_text())


def _job_text(section: str | None = None, key: str | None = None, value: str | None = None) -> str:
    sections = {name: dict(fields) for name, fields in BASE_JOB.items()}
    if section is not None:
        fields = sections.setdefault(section, {})
        if value is None:
            fields.pop(key, None)
        else:
            fields[key] = value
        if (section, key) == ("detector", "weights") and value in ('"garbage.pt"', '"missing.pt"'):
            fields.pop("detections_dir")  # precomputed detections win over weights, which are then not read
    return "".join(
        f"[{name}]\n" + "".join(f"{k} = {v}\n" for k, v in fields.items()) for name, fields in sections.items()
    )


def _workspace(archive, root: Path) -> Path:
    """A job folder with one clip, its detections and camera file, and a garbage weights file."""
    for name in ("videos", "det", "zones"):
        (root / name).mkdir(parents=True)
    clip = archive.clips()[0]
    shutil.copy(clip, root / "videos")
    shutil.copy(archive.detections / f"{clip.stem}.txt", root / "det")
    shutil.copy(archive.zones / "cam1.yaml", root / "zones")
    (root / "garbage.pt").write_bytes(b"this is not a checkpoint" * 20)
    return root


def _assert_refused(result, path: Path, field: str, words: str, root: Path) -> None:
    lines = result.stderr.splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert line.startswith("error: ") and str(path) in line, line
    assert field in line and words in line, line
    assert not (root / "out").exists(), "something was written"


@pytest.mark.parametrize("case", JOB_CASES, ids=[c[0] for c in JOB_CASES])
def test_bad_job_file_is_one_line_naming_the_field(case, archive, forked_cli, tmp_path):
    _, section, key, value, field, words = case
    root = _workspace(archive, tmp_path / "job")
    job = root / "job.toml"
    job.write_text(_job_text(section, key, value))
    result = forked_cli.run(["process", "--job", str(job), "--quiet"], cwd=root, scratch=tmp_path)
    _assert_refused(result, job, field, words, root)


@pytest.mark.parametrize("case", JOB_TEXTS, ids=[c[0] for c in JOB_TEXTS])
def test_a_file_that_is_no_job_file_is_one_line(case, archive, forked_cli, tmp_path):
    _, text, field, words = case
    root = _workspace(archive, tmp_path / "job")
    job = root / "job.toml"
    job.write_text(text)
    result = forked_cli.run(["process", "--job", str(job), "--quiet"], cwd=root, scratch=tmp_path)
    _assert_refused(result, job, field, words, root)


def test_missing_and_binary_job_files(archive, forked_cli, tmp_path):
    root = _workspace(archive, tmp_path / "job")
    missing = root / "nope.toml"
    result = forked_cli.run(["process", "--job", str(missing), "--quiet"], cwd=root, scratch=tmp_path)
    _assert_refused(result, missing, "", "job file not found", root)
    binary = root / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01garbage")
    result = forked_cli.run(["process", "--job", str(binary), "--quiet"], cwd=root, scratch=tmp_path)
    _assert_refused(result, binary, "", "not", root)


def test_every_zone_case_is_one_line_naming_the_field(archive, good_zones, forked_cli, tmp_path):
    cases = _zone_cases(good_zones)
    assert len(cases) + len(JOB_CASES) + len(JOB_TEXTS) + 2 >= 30
    failures = []
    for name, content, field, words in cases:
        root = _workspace(archive, tmp_path / name)
        zones_file = root / "zones" / "cam1.yaml"
        if isinstance(content, bytes):
            zones_file.write_bytes(content)
        else:
            zones_file.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
        job = root / "job.toml"
        job.write_text(_job_text())
        result = forked_cli.run(["process", "--job", str(job), "--quiet"], cwd=root, scratch=root)
        try:
            _assert_refused(result, zones_file, field, words, root)
        except AssertionError as exc:
            failures.append(f"{name}: {exc}")
    assert not failures, "\n".join(failures)


def test_through_the_console_script_an_existing_database_keeps_its_bytes(archive, clean, tmp_path):
    """The same refusals from the installed ``traffic-job`` script, with a database that already exists."""
    root = _workspace(archive, tmp_path / "job")
    db = root / "out" / "traffic.duckdb"
    db.parent.mkdir()
    shutil.copy(clean.db, db)
    before = hashlib.sha256(db.read_bytes()).hexdigest()
    (root / "zones" / "bad.yaml").write_text("not: [valid\n")  # a camera no video of tonight's belongs to
    cases = [
        (_job_text("video", "sample_fps", "-5"), None, "video.sample_fps"),
        (_job_text(), "frame_size: big\n", "frame_size"),
        (_job_text("input", "folders", '["nope"]'), None, "input.folders[0]"),
    ]
    for job_text, zones_text, field in cases:
        job = root / "job.toml"
        job.write_text(job_text)
        if zones_text:
            (root / "zones" / "cam1.yaml").write_text(f"camera: cam1\n{zones_text}")
        result = run_cli(["process", "--job", str(job), "--quiet"], cwd=root)
        assert result.returncode == 2 and len(result.stderr.splitlines()) == 1, result.stderr
        assert field in result.stderr
        assert hashlib.sha256(db.read_bytes()).hexdigest() == before


def test_bad_command_line_values_exit_2_before_anything_is_written(archive, forked_cli, tmp_path):
    root = _workspace(archive, tmp_path / "job")
    for args, words in [
        (["--sample-fps", "-5"], "--sample-fps"),
        (["--kf", "abc"], "--kf"),
        (["--detections", "nope"], "detector.detections_dir"),
        (["--zones", "nope"], "output.zones"),
        (["--db", "videos"], "output.database"),
        (["--db", "out/t.duckdb"], "out does not exist (check the path, or give --create-dirs)"),  # no folders made
        (["--sample-fps", "1e-320"], "video.sample_fps"),
    ]:
        result = forked_cli.run(
            ["process", "videos", "--detections", "det", "--db", "t.duckdb", *args, "--quiet"],
            cwd=root,
            scratch=tmp_path,
        )
        assert result.returncode == 2, (args, result.stderr)
        assert words in result.stderr, (args, result.stderr)
        assert not (root / "out").exists() and not (root / "t.duckdb").exists()


def test_what_the_command_line_replaces_in_the_job_file_is_not_checked(archive, forked_cli, tmp_path):
    """A job file written for the server (its folders, zones and weights not on this machine) runs here with the
    videos, --zones and --detections given: only the paths the run reads are checked, and the weights the det
    files stand in for are named as unused."""
    root = _workspace(archive, tmp_path / "job")
    job = root / "server.toml"
    job.write_text(
        '[input]\nfolders = ["/srv/none/videos"]\n[output]\ndatabase = "out/traffic.duckdb"\n'
        'zones = "/srv/none/zones"\n[detector]\nweights = "/srv/none/yolov5s.pt"\n'
    )
    given = ["--job", str(job), "--detections", "det", "--quiet"]
    result = forked_cli.run(["process", "videos", "--zones", "zones", *given], cwd=root, scratch=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "note: detector.weights (/srv/none/yolov5s.pt) is set, but the det files of" in result.stderr
    assert (root / "out" / "traffic.duckdb").is_file()
    for args, words in (
        (["process", "--zones", "zones", *given], "input.folders[0]: /srv/none/videos not found"),
        (["process", "videos", *given], "output.zones: folder /srv/none/zones does not exist"),
    ):
        refused = forked_cli.run(args, cwd=root, scratch=tmp_path)
        assert refused.returncode == 2 and f"{job}: {words}" in refused.stderr, (args, refused.stderr)
