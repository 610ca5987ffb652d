"""MOTChallenge lines that cannot be one box are refused naming the file and line, never dropped."""

from __future__ import annotations

import pytest

from app.common.motfile import read_mot
from app.errors import InputFormatError


@pytest.mark.parametrize(
    "line, message",
    [
        ("1,-1,nan,10,20,20,0.9,0,-1,-1", "not a finite number"),
        ("1,-1,10,10,inf,20,0.9,0,-1,-1", "not a finite number"),
        ("nan,-1,10,10,20,20,0.9,0,-1,-1", "not a finite number"),
        ("1,-1,10,10,-20,20,0.9,0,-1,-1", "negative box width or height"),
        ("1.5,-1,10,10,20,20,0.9,0,-1,-1", "frame must be an integer >= 1"),
        ("1,-1,10,10,20", "expected at least 6 columns"),
    ],
)
def test_a_line_that_is_no_box_is_refused_naming_it(tmp_path, line, message):
    path = tmp_path / "seq.txt"
    path.write_text(f"1,-1,1,1,5,5,0.8,0,-1,-1\n{line}\n")
    with pytest.raises(InputFormatError, match=rf"seq\.txt:2: {message}"):
        read_mot(path)
