"""Each report declares the options it takes (app.report.REPORTS); the command line offers all and asks none."""

from __future__ import annotations

import inspect

from app.report import REPORTS, Report
from app.report.table import REPORT_KINDS


def test_every_report_takes_the_options_it_declares_and_no_other():
    common = {"db_path", "camera", "start", "end"}
    for kind, report in REPORTS.items():
        parameters = set(inspect.signature(report.build).parameters)
        assert common <= parameters, kind
        assert parameters - common == set(report.options), kind
    assert set(REPORTS) | {"accuracy"} == set(REPORT_KINDS)


def test_a_report_is_handed_only_its_own_options():
    seen = {}

    def build(db, camera=None, start=None, end=None, interval_min=15):
        seen.update(db=db, camera=camera, interval_min=interval_min)
        return "table"

    report = Report(build, ("interval_min",))
    assert report.table("db", camera="c", interval_min=60, only_recorded=True) == "table"
    assert seen == {"db": "db", "camera": "c", "interval_min": 60}
