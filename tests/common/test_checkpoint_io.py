"""The frame every checkpoint format of this project shares (detector, embedder, type classifier): the payload's
format tag, version, tensors and metadata, and the one reader that checks them."""

from __future__ import annotations

import pytest
import torch

from app import __version__
from app.common.checkpoint_io import format_payload, load_format_checkpoint, save_plain_checkpoint
from app.errors import WeightsError


def test_a_payload_written_is_read_back_with_its_fields_tensors_and_metadata(tmp_path):
    weight = torch.arange(6.0).reshape(2, 3).t()  # not contiguous: stored contiguous
    payload = format_payload("traffic-job-thing", 2, {"width": 4}, {"w": weight}, {"epochs": 3})
    path = save_plain_checkpoint(payload, tmp_path / "thing.pt")
    loaded = load_format_checkpoint(path, "traffic-job-thing", (1, 2), "thing")
    assert (loaded["format"], loaded["format_version"], loaded["width"]) == ("traffic-job-thing", 2, 4)
    assert loaded["metadata"] == {"traffic_job_version": __version__, "epochs": 3}
    assert torch.equal(loaded["state_dict"]["w"], weight) and loaded["state_dict"]["w"].is_contiguous()


@pytest.mark.parametrize(
    ("fmt", "version", "message"),
    [
        ("traffic-job-other", 1, "not a traffic-job thing (no format 'traffic-job-thing')"),
        ("traffic-job-thing", 3, "thing version 3, expected 1 or 2"),
    ],
)
def test_another_format_or_version_is_one_line_naming_the_file(tmp_path, fmt, version, message):
    path = save_plain_checkpoint(format_payload(fmt, version, {}, {}, {}), tmp_path / "x.pt")
    with pytest.raises(WeightsError) as caught:
        load_format_checkpoint(path, "traffic-job-thing", (1, 2), "thing")
    assert str(caught.value) == f"{path}: {message}"


def test_pickled_code_is_refused(tmp_path):
    path = tmp_path / "code.pt"
    torch.save({"format": "traffic-job-thing", "format_version": 1, "hook": WeightsError("x")}, path)
    with pytest.raises(WeightsError, match="holds pickled code, not a plain traffic-job thing"):
        load_format_checkpoint(path, "traffic-job-thing", (1,), "thing")
