"""The one line reader of the text annotation formats: line numbers, blank and comment lines, unreadable files."""

from __future__ import annotations

import locale

import pytest

from app.common.text_lines import text_lines
from app.errors import InputFormatError


def test_lines_are_numbered_in_the_file_and_stripped_and_blank_ones_passed_over(tmp_path):
    path = tmp_path / "boxes.txt"
    path.write_text("1,2,3,4\n\n   \n  5 6 7 8  \r\n# a note\n")
    assert list(text_lines(path)) == [(1, "1,2,3,4"), (4, "5 6 7 8"), (5, "# a note")]
    assert list(text_lines(path, comment="#")) == [(1, "1,2,3,4"), (4, "5 6 7 8")]


def test_an_empty_file_has_no_lines(tmp_path):
    (tmp_path / "empty.txt").write_text("")
    assert list(text_lines(tmp_path / "empty.txt")) == []


def test_a_missing_file_is_one_line_naming_it(tmp_path):
    path = tmp_path / "gone.txt"
    with pytest.raises(InputFormatError, match=r"gone\.txt: cannot read: No such file"):
        list(text_lines(path))


@pytest.mark.skipif(
    locale.getpreferredencoding(False).lower().replace("-", "") != "utf8", reason="decodes any byte outside UTF-8"
)
def test_a_file_that_is_not_text_is_one_line_naming_it(tmp_path):
    path = tmp_path / "binary.txt"
    path.write_bytes(b"1,2,3\n\xff\xfe\x00\n")
    with pytest.raises(InputFormatError, match=r"binary\.txt: cannot read: .*codec"):
        list(text_lines(path))
