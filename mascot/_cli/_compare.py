"""`mascot compare`: runs side by side, their key metrics in one table and figures that
overlay them."""

from __future__ import annotations

import sys
from pathlib import Path

from .._keypath import escape
from ._common import EXIT_OK


def add_parsers(sub) -> None:
    """Add the `compare` command to the subparsers `sub`."""
    c = sub.add_parser(
        "compare",
        help="put runs side by side: a table of their key metrics and figures that overlay "
        "their outputs, spreads and inputs",
        description="Compare two or more run folders (mascot run, mascot reproduce): print a "
        "table of their key metrics and write comparison.json, comparison.md and the figures "
        "outputs.png, spread.png and inputs.png into --out.",
    )
    c.add_argument("folders", nargs="+", metavar="DIR", help="the run folders, two or more")
    c.add_argument("--out", required=True, metavar="DIR", help="the folder to write")
    c.add_argument("--force", action="store_true", help="replace an --out that mascot wrote")
    c.add_argument(
        "--label",
        action="append",
        metavar="NAME",
        dest="labels",
        help="the label of a run, once per run in the order of the folders (default: the "
        "scenario's name)",
    )
    c.set_defaults(handler=cmd_compare)


def cmd_compare(args) -> int:
    """`mascot compare DIR DIR ... --out DIR`: the table on stdout, the folder written."""
    from .._compare import _compare

    comparison = _compare(
        args.folders,
        out=args.out,
        labels=args.labels,
        force=args.force,
        option="--force",
        labels_option="--label",
        given=args.folders,
    )
    sys.stdout.write(comparison.text())
    sys.stdout.flush()
    out = Path(args.out).expanduser().absolute()
    print(escape(f"comparison written to {out}/"), file=sys.stderr)
    return EXIT_OK
