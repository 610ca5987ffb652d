"""The job file loader: defaults, overrides, and one precise line for every malformed file."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

from app.config import JobConfig, check_paths, load_job, tracker_preset
from app.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


def test_shipped_nightly_job_loads():
    config = load_job(REPO / "jobs" / "nightly.toml")
    assert config.tracker == tracker_preset("counting")
    paper = tracker_preset("paper")
    assert paper.lifecycle.n_init == 6 and paper.association.max_iou_distance == 0.5  # paper 5.1
    assert paper.association.min_conf == 0.5
    assert config.detector.conf_threshold == 0.5
    assert config.video.sample_fps == 10.0
    assert config.zones_dir == (REPO / "zones").resolve()


def test_the_shipped_nightly_jobs_tracker_keys_are_the_counting_presets_and_a_preset_change_takes(tmp_path):
    """Its tracker keys are comments showing the counting preset's values: set, they would override any other
    preset, so ``preset = "paper"`` in a copy of the file would still track with the counting settings."""
    text = (REPO / "jobs" / "nightly.toml").read_text()
    section = text[text.index("[tracker]") : text.index("[analytics]")]
    shown = [line[2:].split("#")[0] for line in section.splitlines() if re.match(r"^# [a-z_]+ = ", line)]
    assert len(shown) > 20
    uncommented = tmp_path / "counting.toml"
    uncommented.write_text("[tracker]\n" + "\n".join(shown) + "\n")
    assert load_job(uncommented).tracker == tracker_preset("counting")
    for preset in ("paper", "moving"):
        other = tmp_path / f"{preset}.toml"
        other.write_text(
            text.replace('preset = "counting"', f'preset = "{preset}"').replace("../zones", str(REPO / "zones"))
        )
        assert load_job(other).tracker == tracker_preset(preset)


def test_command_line_overrides_the_file_and_a_key_not_given_keeps_it(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text('[tracker]\nkf = "xyah"\nn_init = 3\n[video]\nsample_fps = 5\n')
    config = load_job(job, {"tracker": {"kf": "xywh"}, "video": {"sample_fps": None}})
    assert config.tracker.kf == "xywh"
    assert config.tracker.lifecycle.n_init == 3
    assert config.video.sample_fps is None  # None is the native rate, given on the command line
    assert load_job(job).video.sample_fps == 5.0


def test_relative_paths_resolve_against_the_job_file(tmp_path):
    (tmp_path / "zones").mkdir()
    job = tmp_path / "sub" / "job.toml"
    job.parent.mkdir()
    job.write_text('[output]\ndatabase = "../t.duckdb"\nzones = "../zones"\n')
    config = load_job(job)
    assert config.database == (tmp_path / "t.duckdb").resolve()
    assert config.zones_dir == (tmp_path / "zones").resolve()


def test_tracking_hash_ignores_paths_but_not_parameters():
    base = JobConfig()
    moved = load_job(None, {"output": {"database": "/elsewhere/x.duckdb"}, "detector": {"batch_size": 2}})
    changed = load_job(None, {"tracker": {"n_init": 4}})
    assert base.tracking_hash() == moved.tracking_hash()
    assert base.tracking_hash() != changed.tracking_hash()


def test_analytics_settings_and_zones_change_only_the_analytics_hash():
    base = JobConfig()
    analytics = load_job(None, {"analytics": {"min_crossing_distance_px": 5.0}})
    unread = load_job(
        None, {"analytics": {"flow_interval_min": 60}, "detector": {"device": "cuda", "precision": "float32"}}
    )
    assert base.tracking_hash() == analytics.tracking_hash() == unread.tracking_hash()
    assert base.analytics.rows_hash("z") != analytics.analytics.rows_hash("z")
    assert base.analytics.rows_hash("z") == unread.analytics.rows_hash("z")  # nothing reads flow_interval_min
    assert base.analytics.rows_hash("zones-a") != base.analytics.rows_hash("zones-b")


def test_van_from_and_extra_classes_are_tracking_settings():
    base = JobConfig()
    van = load_job(None, {"detector": {"van_from": "truck"}})
    extra = load_job(None, {"detector": {"extra_classes": ["motorcycle"]}})
    assert len({base.tracking_hash(), van.tracking_hash(), extra.tracking_hash()}) == 3
    with pytest.raises(ConfigError, match="detector.extra_classes: .* may list only motorcycle and bicycle"):
        load_job(None, {"detector": {"extra_classes": ["person"]}})


BAD_JOBS = [
    ("[tracker]\nn_init = 0\n", "tracker.n_init", "must be > 0"),
    ("[tracker]\nn_init = 2.5\n", "tracker.n_init", "expected an integer"),
    ('[tracker]\nn_init = "six"\n', "tracker.n_init", "expected an integer"),
    ('[tracker]\nkf = "xyz"\n', "tracker.kf", "must be one of"),
    ("[tracker]\nmax_age = -1\n", "tracker.max_age", "must be > 0"),
    ("[tracker]\nmax_iou_distance = 1.5\n", "tracker.max_iou_distance", "between 0 and 1"),
    ("[tracker]\nappearance_weight_z = -0.1\n", "tracker.appearance_weight_z", "between 0 and 1"),
    ('[tracker]\nreid = "resnet50"\n', "tracker.reid", "must be none, cnn, resnet36"),
    ("[tracker]\nmin_conf = true\n", "tracker.min_conf", "expected a number"),
    ("[tracker]\nsurprise = 1\n", "tracker.surprise", "unknown key"),
    ("[video]\nsample_fps = -5\n", "video.sample_fps", "must be > 0"),
    ("[video]\nsample_fps = 0\n", "video.sample_fps", "must be > 0"),
    ('[video]\nsample_fps = "fast"\n', "video.sample_fps", "expected a number"),
    ('[video]\nkeep_partial = "yes"\n', "video.keep_partial", "expected true or false"),
    ("[detector]\nconf_threshold = 2\n", "detector.conf_threshold", "between 0 and 1"),
    ("[detector]\nimg_size = 650\n", "detector.img_size", "multiple of 32"),
    ('[detector]\nbackend = "tensorrt"\n', "detector.backend", "must be one of"),
    ("[detector]\nbatch_size = 0\n", "detector.batch_size", "must be > 0"),
    ("[detector]\nweights = 5\n", "detector.weights", "expected a path"),
    ("[analytics]\nflow_interval_min = 0\n", "analytics.flow_interval_min", "must be > 0"),
    ("[analytics]\ndwell_dropout_s = -1\n", "analytics.dwell_dropout_s", "must be >= 0"),
    ('[input]\nfolders = "/videos"\n', "input.folders", "expected a list"),
    ("[input]\npatterns = []\n", "input.patterns", "at least one pattern"),
    ("[input]\npatterns = [1]\n", "input.patterns[0]", "expected a string"),
    ('[input]\ncamera_pattern = "(unclosed"\n', "input.camera_pattern", "not a valid regular expression"),
    ('[input]\ncamera_pattern = "^cam"\n', "input.camera_pattern", "named group"),
    ('[output]\nzones = "/no/such/folder"\n', "output.zones", "does not exist"),
    ("[output]\nlock_timeout_s = -3\n", "output.lock_timeout_s", "must be >= 0"),
    ('[output]\ndb = "x.duckdb"\n', "output.db", "unknown key"),
    ('[outputs]\ndatabase = "x.duckdb"\n', "[outputs]", "unknown section"),
    ("tracker = 5\n", "[tracker]", "expected a table"),
    ("[tracker\nkf = 1\n", "not valid TOML", ""),
    ("[output]\nlock_timeout_s = inf\n", "output.lock_timeout_s", "must be finite"),
    ("[tracker]\nlink_max_distance = inf\n", "tracker.link_max_distance", "must be finite"),
    ("[tracker]\nrescue_min_density = 1.5\n", "tracker.rescue_min_density", "must be between 0 and 1"),
    ("[tracker]\ncrowded_n_init = -1\n", "tracker.crowded_n_init", "must be >= 0"),
    ("[tracker]\ncrowd_radius = 0\n", "tracker.crowd_radius", "must be > 0"),
    ('[input]\npatterns = ["/etc/*"]\n', "input.patterns", "not absolute paths"),
    ('[input]\npatterns = ["*.mp4", ""]\n', "input.patterns", "empty pattern"),
    ('[input]\nstart_format = "%Q%Q"\n', "input.start_format", "not a strptime format"),
    ('[input]\nstart_format = "20240101"\n', "input.start_format", "strptime directives"),
    ('[input]\ndefault_camera = "../evil"\n', "input.default_camera", "not a valid camera id"),
    ("[video]\nsample_fps = 1e-320\n", "video.sample_fps", "between 0.001 and 1000"),
    ("[video]\nsample_fps = 1e9\n", "video.sample_fps", "between 0.001 and 1000"),
    ("[tracker]\nn_init = " + "[" * 20000 + "]" * 20000 + "\n", "nested too deeply", ""),
]


@pytest.mark.parametrize("text,field,message", BAD_JOBS, ids=[b[1] + ":" + b[2] for b in BAD_JOBS])
def test_bad_job_file_gives_one_line_naming_file_and_field(tmp_path, text, field, message):
    job = tmp_path / "bad.toml"
    job.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_job(job)
    line = str(info.value)
    assert "\n" not in line
    assert line.startswith(str(job))
    assert field in line and message in line


def test_missing_job_file(tmp_path):
    with pytest.raises(ConfigError, match="job file not found"):
        load_job(tmp_path / "nope.toml")


def test_output_database_that_is_a_folder(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text(f'[output]\ndatabase = "{tmp_path}"\n')
    with pytest.raises(ConfigError, match="output.database: .* is a folder"):
        load_job(job)


def test_check_paths_names_missing_weights_and_missing_detector(tmp_path):
    with pytest.raises(ConfigError, match="detector.weights: file .* not found"):
        check_paths(load_job(None, {"detector": {"weights": str(tmp_path / "w.pt")}}))
    with pytest.raises(ConfigError, match="neither weights nor detections_dir"):
        check_paths(load_job(None))


def test_check_paths_names_missing_embedder_files(tmp_path):
    dets = {"detections_dir": str(tmp_path)}
    with pytest.raises(ConfigError, match="tracker.reid: ONNX embedder .* not found"):
        check_paths(load_job(None, {"detector": dets, "tracker": {"reid": f"onnx:{tmp_path / 'x.onnx'}"}}))
    with pytest.raises(ConfigError, match="tracker.reid_weights: --reid resnet36 needs"):
        check_paths(load_job(None, {"detector": dets, "tracker": {"reid": "resnet36"}}))


@pytest.mark.parametrize("pattern", ["../../*", "../*.mp4", "night/../../*.avi", "..\\\\*.mp4"])
def test_a_pattern_reaching_outside_the_input_folders_is_refused(tmp_path, pattern):
    job = tmp_path / "job.toml"
    job.write_text(f'[input]\nfolders = ["."]\npatterns = [{json.dumps(pattern)}]\n')
    with pytest.raises(ConfigError, match=r"input\.patterns: .* must match files inside the input folders"):
        load_job(job)


@pytest.mark.parametrize(
    "setting, field, message",
    [
        ("n_init = 1000000000000", "tracker.n_init", "must be at most 1000 hits"),
        ("confirm_s = 1e9", "tracker.confirm_s", "must be at most 60 seconds"),
        ("crowded_n_init = 100000", "tracker.crowded_n_init", "must be at most 1000 hits"),
    ],
)
def test_a_confirmation_no_track_could_ever_reach_is_refused(tmp_path, setting, field, message):
    job = tmp_path / "job.toml"
    job.write_text(f'[tracker]\npreset = "counting"\n{setting}\n')
    with pytest.raises(ConfigError) as info:
        load_job(job)
    assert f"{job}: {field}: " in str(info.value) and message in str(info.value)


@pytest.mark.parametrize(
    "setting, field", [("min_conf = 0.05", "tracker.min_conf"), ("low_conf = 0.6", "tracker.low_conf")]
)
def test_min_conf_below_low_conf_is_refused_naming_the_key(tmp_path, setting, field):
    job = tmp_path / "job.toml"
    job.write_text(f'[tracker]\npreset = "counting"\n{setting}\n')
    with pytest.raises(ConfigError) as info:
        load_job(job)
    assert str(info.value).startswith(f"{job}: {field}: ") and "low_conf must be at most min_conf" in str(info.value)
    assert (
        load_job(None, {"tracker": {"low_conf": 1.0, "min_conf": 0.3}}).tracker.association.low_conf == 1.0
    )  # 1: pass off


def test_command_line_settings_are_typed_values_checked_by_the_job_files_rules(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = load_job(None, {"output": {"database": Path("t.duckdb")}, "input": {"patterns": ("*.avi",)}})
    assert config.database == tmp_path / "t.duckdb" and config.inputs.patterns == ("*.avi",)
    with pytest.raises(ConfigError, match=r"^command line: video.sample_fps: -2.0 must be > 0$"):
        load_job(None, {"video": {"sample_fps": -2.0}})
    with pytest.raises(ConfigError, match=r"^command line: tracker.n_init: expected an integer, got 2.5$"):
        load_job(None, {"tracker": {"n_init": 2.5}})


def test_a_commands_defaults_sit_below_the_job_file_and_the_options_given_above_it(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text("[detector]\nconf_threshold = 0.6\n")
    defaults = {"detector": {"conf_threshold": 0.001, "backend": "torch"}}
    assert load_job(None, defaults=defaults).detector.conf_threshold == 0.001
    from_job = load_job(job, defaults=defaults)
    assert from_job.detector.conf_threshold == 0.6 and from_job.detector.backend == "torch"
    assert load_job(job, {"detector": {"conf_threshold": 0.3}}, defaults).detector.conf_threshold == 0.3


@pytest.mark.parametrize("spelling", ['"native"', '"none"', '""'])
def test_the_job_file_spells_the_native_rate_native(tmp_path, spelling):
    job = tmp_path / "job.toml"
    job.write_text(f"[video]\nsample_fps = {spelling}\n")
    assert load_job(job).video.sample_fps is None
    assert json.loads(load_job(job).to_json())["video"]["sample_fps"] is None


def test_every_settings_dataclass_lives_in_config():
    """A ``*Config`` dataclass anywhere in app/ but app/config.py is a setting that moved out of the one shape."""
    elsewhere = []
    for path in sorted((REPO / "app").rglob("*.py")):
        if path == REPO / "app" / "config.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef) and node.name.endswith("Config") and node.decorator_list:
                elsewhere.append(f"{path.relative_to(REPO)}:{node.name}")
    assert elsewhere == []


def test_tracker_settings_that_do_nothing_next_to_the_others_get_a_note(tmp_path):
    from app.config import ineffective_settings, load_job

    assert ineffective_settings(load_job(None)) == []
    assert ineffective_settings(load_job(None, {"tracker": {"preset": "paper"}})) == []
    counting = load_job(None, {"tracker": {"max_age": 5}})
    assert ineffective_settings(counting) == [
        "tracker.max_age (5 frames) has no effect while tracker.max_age_s is set (0.5 s): a track's unseen life "
        "is counted in seconds"
    ]
    paper = load_job(None, {"tracker": {"preset": "paper", "low_conf": 0.2, "max_age": 12}})
    assert ineffective_settings(paper) == [
        "tracker.low_conf (0.2) has no effect with tracker.association = 'cascade': the matching cascade has no "
        "low-confidence pass"
    ]
    assert ineffective_settings(load_job(None, {"tracker": {"preset": "paper", "max_age": 12, "max_age_s": 1.0}}))
    weights = tmp_path / "embedder.pt"
    weights.write_bytes(b"")
    assert ineffective_settings(load_job(None, {"tracker": {"reid_weights": weights}})) == [
        f"tracker.reid_weights ({weights}) is not used with tracker.reid = 'none': the tracker matches by motion "
        "only (give --reid resnet36 or cnn to use the checkpoint); it still enters the tracking settings, so "
        "setting or changing it re-detects stored videos"
    ]
    onnx = load_job(None, {"tracker": {"reid": f"onnx:{weights}", "reid_weights": weights}})
    assert "is not used with tracker.reid = 'onnx:" in ineffective_settings(onnx)[0]
    assert ineffective_settings(load_job(None, {"tracker": {"reid": "resnet36", "reid_weights": weights}})) == []


def test_only_the_commands_that_track_note_tracker_settings_without_effect(tmp_path):
    from click.testing import CliRunner

    from app.cli import main

    job = tmp_path / "job.toml"
    job.write_text(f'[output]\ndatabase = "{tmp_path / "t.duckdb"}"\n[tracker]\nmax_age = 5\n')
    det = tmp_path / "seq.txt"
    det.write_text("1,-1,10,10,20,20,0.9,1\n2,-1,11,10,20,20,0.9,1\n")
    note = "note: tracker.max_age (5 frames) has no effect while tracker.max_age_s is set"
    tracked = CliRunner().invoke(
        main, ["track", "--detections", str(det), "--out", str(tmp_path / "out"), "--job", str(job)]
    )
    assert tracked.exit_code == 0 and note in tracked.stderr, tracked.output
    assert CliRunner().invoke(main, ["db", "upgrade", "--db", str(tmp_path / "t.duckdb")]).exit_code == 0
    status = CliRunner().invoke(main, ["db", "status", "--job", str(job)])
    assert status.exit_code == 0 and "note:" not in status.stderr, status.output


def test_tracking_changes_name_what_re_detects_a_stored_video(tmp_path):
    """Only settings of the tracking hash; a key a stored run did not know yet counts at its old behaviour."""
    stored = json.loads(load_job(None).to_json())
    assert load_job(None).tracking_changes(stored) == []
    changed = load_job(None, {"video": {"sample_fps": 10.0}, "detector": {"batch_size": 2}, "tracker": {"kf": "xyah"}})
    assert changed.tracking_changes(stored) == ['video.sample_fps: "native" -> 10.0', 'tracker.kf: "xywh" -> "xyah"']
    del stored["tracker"]["duplicate_iou"]  # a run from before the setting existed
    assert load_job(None).tracking_changes(stored) == []
    assert load_job(None, {"tracker": {"duplicate_iou": 0.7}}).tracking_changes(stored) == [
        "tracker.duplicate_iou: 0.0 -> 0.7"
    ]
    model = tmp_path / "types.pt"
    with_classifier = load_job(None, {"classifier": {"type_classifier": model}})
    assert with_classifier.tracking_changes(stored) == [f'classifier.type_classifier: unset -> "{model}"']
    assert load_job(None).tracking_changes(json.loads(with_classifier.to_json())) == [
        f'classifier.type_classifier: "{model}" -> unset'
    ]
