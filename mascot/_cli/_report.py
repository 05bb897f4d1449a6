"""`mascot report`: the self-contained `report.html` of a results folder."""

from __future__ import annotations

import sys
from pathlib import Path

from .._keypath import escape
from ._common import EXIT_OK


def add_parsers(sub) -> None:
    """Add the `report` command to the subparsers `sub`."""
    r = sub.add_parser(
        "report",
        help="write report.html into a results folder: claims checked, figures, metrics, "
        "assumptions and the scenario, in one page that loads nothing else",
    )
    r.add_argument("folder", help="a folder written by mascot run, reproduce, ensemble or sweep")
    r.set_defaults(handler=cmd_report)


def cmd_report(args) -> int:
    """`mascot report`: write `report.html` into the folder and print its path."""
    from .._errors import MascotError
    from .._report import write_report

    folder = Path(args.folder)
    if not folder.is_dir():
        raise MascotError(f"{folder}: is not a folder; give a results folder")
    path = write_report(folder)
    print(escape(f"report written to {path}"), file=sys.stderr)
    return EXIT_OK
