"""The [classifier] section of the job file: paths, rules, and its place in the tracking hash."""

from __future__ import annotations

import pytest

from app.config import check_paths, load_job
from app.errors import ConfigError


def test_classifier_section_is_read_resolved_and_checked(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text('[classifier]\ntype_classifier = "models/types.pt"\nmin_confidence = 0.8\n')
    config = load_job(job)
    assert config.classifier.type_classifier == (tmp_path / "models" / "types.pt").resolve()
    assert config.classifier.min_confidence == 0.8
    with pytest.raises(ConfigError, match="classifier.type_classifier: file .* not found"):
        check_paths(load_job(job, {"detector": {"detections_dir": str(tmp_path)}}))
    job.write_text("[classifier]\nmin_confidence = 1.5\n")
    with pytest.raises(ConfigError, match="classifier.min_confidence"):
        load_job(job)


def test_a_classifier_enters_the_tracking_hash_only_when_set(tmp_path):
    plain = load_job(None)
    assert load_job(None, {"classifier": {"min_confidence": 0.9}}).tracking_hash() == plain.tracking_hash()
    with_model = load_job(None, {"classifier": {"type_classifier": str(tmp_path / "types.pt")}})
    assert with_model.tracking_hash() != plain.tracking_hash()
