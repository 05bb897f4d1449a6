"""`mascot export`: a results folder as MATLAB or CSV files."""

from __future__ import annotations

from ._common import EXIT_OK, console


def add_parsers(sub) -> None:
    """Add the `export` command to the subparsers `sub`."""
    e = sub.add_parser(
        "export",
        help="write a results folder as a MATLAB .mat file or CSV tables",
        description="Write the dataset and metrics of a results folder (mascot run, reproduce, "
        "ensemble) as one MATLAB .mat file (--format mat) or one wide CSV table per variable "
        "(--format csv: a row per output time, a column per agent; variables.csv lists them).",
    )
    e.add_argument("folder", metavar="DIR", help="the results folder")
    e.add_argument("--format", choices=("csv", "mat"), required=True, dest="fmt", help="csv or mat")
    e.add_argument("--out", help="the folder to write into (default: DIR/export)")
    e.set_defaults(handler=cmd_export)


def cmd_export(args) -> int:
    """`mascot export DIR --format csv|mat`."""
    from .._export import export_results

    written = export_results(args.folder, args.fmt, out=args.out)
    folder = written[0].parent if written else args.out
    console().print(f"{len(written)} file(s) written to {folder}/")
    return EXIT_OK
