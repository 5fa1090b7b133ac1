"""``python -m wipservo``: the command line (:mod:`wipservo.cli.main`)."""

from .cli.main import main

main()
