"""``python -m app``: the ``traffic-job`` command line, for environments without the console script."""

from app.cli import main

main(prog_name="traffic-job")
