"""The tracker's configuration in sections (lifecycle, association, appearance, refinement) behind the job file's
flat ``[tracker]`` table: the same keys, the same meaning, the same hashes as when it was one flat dataclass."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import pytest

from app.config import (
    AppearanceConfig,
    AssociationConfig,
    JobConfig,
    LifecycleConfig,
    RefinementConfig,
    TrackerConfig,
    load_job,
    tracker_preset,
)
from app.track.association import Cascade, ObservationCentric
from app.track.tracker import Tracker

EVERY_KEY = {
    "kf": "xyah",
    "preset": "counting",
    "max_age": 7,
    "n_init": 4,
    "confirm_s": 0.8,
    "fast_confirm_conf": 0.9,
    "crowded_n_init": 6,
    "crowd_radius": 1.5,
    "tentative_max_gap_s": 0.2,
    "max_age_s": 0.7,
    "parked_max_age_s": 100.0,
    "parked_speed": 0.3,
    "max_coast_s": 2.0,
    "association": "observation",
    "min_conf": 0.6,
    "low_conf": 0.2,
    "duplicate_iou": 0.6,
    "max_iou_distance": 0.6,
    "low_max_iou_distance": 0.3,
    "gating_chi2_quantile": 0.9,
    "birth_reach": 5.0,
    "track_reach": 3.0,
    "direction_weight": 0.4,
    "reach_max_angle_deg": 60.0,
    "recovery_iou": 0.3,
    "reid": "none",
    "reid_weights": "embedder.pt",
    "appearance_weight_z": 0.7,
    "max_cosine_distance": 0.3,
    "nn_budget": 50,
    "reid_gating_chi2_quantile": 0.999,
    "reid_skip_iou": 0.5,
    "reid_skip_other_iou": 0.2,
    "reid_refresh_frames": 3,
    "refine": False,
    "link_max_gap_s": 1.5,
    "link_max_distance": 1.2,
    "interpolate_max_gap_s": 0.5,
    "refine_window_s": 60.0,
    "rescue_min_hits": 3,
    "rescue_min_s": 1.0,
    "rescue_min_density": 0.25,
}
"""Every ``[tracker]`` key of the flat TrackerConfig before the sections, each with a value that neither preset
has."""


def _tracker_json(tracker: TrackerConfig) -> dict:
    return json.loads(dataclasses.replace(JobConfig(), tracker=tracker).to_json())["tracker"]


def test_the_tracker_table_has_the_keys_it_had_before_the_sections():
    assert set(_tracker_json(TrackerConfig())) == set(EVERY_KEY)
    assert set(_tracker_json(tracker_preset("counting"))) == set(EVERY_KEY)


ADDED_SINCE = {"duplicate_iou": 0.0}
"""Keys added after the sections, with the value both presets give them (the old behaviour)."""


@pytest.mark.parametrize("preset, digest", [("paper", "5ca5ea6ba37fd537"), ("counting", "3002a0ba604dd3d5")])
def test_both_presets_have_the_settings_they_had_before_the_sections(preset, digest):
    # the digests of the flat TrackerConfig's settings on the commit before the sections (run record, hashes)
    tracker = _tracker_json(tracker_preset(preset))
    assert {key: tracker.pop(key) for key in ADDED_SINCE} == ADDED_SINCE
    settings = json.dumps(tracker, sort_keys=True).encode()
    assert hashlib.sha256(settings).hexdigest()[:16] == digest


def test_every_tracker_key_lands_in_its_section_and_reads_back_the_same(tmp_path):
    job = tmp_path / "job.toml"
    lines = [f"{key} = {json.dumps(value) if not isinstance(value, bool) else str(value).lower()}"
             for key, value in EVERY_KEY.items()]  # fmt: skip
    job.write_text("[tracker]\n" + "\n".join(lines) + "\n")
    tracker = load_job(job).tracker
    assert _tracker_json(tracker) == {**EVERY_KEY, "reid_weights": str((tmp_path / "embedder.pt").resolve())}
    assert tracker.lifecycle.n_init == 4 and tracker.association.strategy == "observation"
    assert tracker.appearance.nn_budget == 50 and tracker.refinement.window_s == 60.0
    assert tracker.refinement.enabled is False and tracker.kf == "xyah"


def test_a_key_set_on_the_command_line_overrides_its_section_only():
    config = load_job(None, {"tracker": {"n_init": 9, "refine_window_s": 30.0}})
    counting = tracker_preset("counting")
    assert config.tracker.lifecycle == dataclasses.replace(counting.lifecycle, n_init=9)
    assert config.tracker.refinement == dataclasses.replace(counting.refinement, window_s=30.0)
    assert config.tracker.association == counting.association and config.tracker.appearance == counting.appearance


def test_the_refinement_window_stays_out_of_the_tracking_hash_and_the_other_keys_do_not():
    base = JobConfig()
    assert load_job(None, {"tracker": {"refine_window_s": 30.0}}).tracking_hash() == base.tracking_hash()
    for key in ("n_init", "max_cosine_distance", "link_max_gap_s", "track_reach"):
        value = EVERY_KEY[key]
        assert load_job(None, {"tracker": {key: value}}).tracking_hash() != base.tracking_hash(), key


def test_the_association_strategy_is_chosen_once_by_name():
    paper, counting = Tracker(TrackerConfig()), Tracker(tracker_preset("counting"))
    assert isinstance(paper.association, Cascade) and paper.association.floor == 0.5
    assert isinstance(counting.association, ObservationCentric) and counting.association.floor == 0.1
    observation = TrackerConfig(association=AssociationConfig(strategy="observation", low_conf=0.2))
    assert isinstance(Tracker(observation).association, ObservationCentric)
    assert Tracker(observation).association.floor == 0.2


def test_with_keys_replaces_job_file_keys_in_their_sections_and_checks_them():
    config = TrackerConfig().with_keys(n_init=2, reid_skip_iou=0.5, refine=True, association="observation")
    assert config == TrackerConfig(
        lifecycle=LifecycleConfig(n_init=2),
        association=AssociationConfig(strategy="observation"),
        appearance=AppearanceConfig(reid_skip_iou=0.5),
        refinement=RefinementConfig(enabled=True),
    )
    with pytest.raises(ValueError, match="tracker.surprise: unknown key"):
        TrackerConfig().with_keys(surprise=1)
    with pytest.raises(ValueError, match="tracker.n_init: 0 must be > 0"):
        TrackerConfig().with_keys(n_init=0)
    assert TrackerConfig().with_keys(reid_weights=Path("x.pt")).appearance.reid_weights == Path("x.pt")


@pytest.mark.parametrize(
    "preset, digest",
    [
        ("counting", "bfae593103fcb9dc781690d2fde5e007321021fb85b2463b0da367b0022e5836"),
        ("paper", "4062fdca1f74cda17d28a0418f0e68ff18abc8103844db00920c7b5505d13813"),
    ],
)
def test_a_setting_added_at_its_old_behaviour_leaves_the_stored_videos_current(preset, digest):
    # the tracking hashes of the default job on d360e40, before duplicate_iou existed: an upgrade that adds a
    # setting at its old behaviour must not re-detect the archive; the setting turned on must
    config = load_job(None, {"tracker": {"preset": preset}})
    assert config.tracking_hash() == digest
    assert load_job(None, {"tracker": {"preset": preset, "duplicate_iou": 0.7}}).tracking_hash() != digest
