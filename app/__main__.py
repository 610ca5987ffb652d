"""``python -m app``: the ``traffic-job`` command line, for environments without the console script."""

from app.cli import run

run()
