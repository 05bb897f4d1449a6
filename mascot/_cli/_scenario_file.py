"""`mascot check` and `mascot init`: validate a scenario file, or write one to edit."""

from __future__ import annotations

import sys
from pathlib import Path

from .._keypath import escape
from ._common import EXIT_ASSUMPTION, EXIT_OK


def add_parsers(sub) -> None:
    """Add the `check` and `init` commands to the subparsers `sub`."""
    chk = sub.add_parser(
        "check",
        help="validate a scenario file without simulating and report the paper's assumptions",
    )
    chk.add_argument("scenario", help="the scenario TOML file")
    chk.set_defaults(handler=cmd_check)
    ini = sub.add_parser("init", help="write a commented scenario template to edit")
    ini.add_argument("file", help="the scenario file to write")
    ini.add_argument(
        "--example",
        default="custom",
        metavar="NAME",
        help="start from a shipped scenario (custom, example1_s1, example1_s2, example2, "
        "third_order, random_network, leader_star; default: custom, a commented template)",
    )
    ini.add_argument("--force", action="store_true", help="replace an existing file")
    ini.set_defaults(handler=cmd_init)


def cmd_check(args) -> int:
    """`mascot check`: the report on stdout; exit 1 when an assumption of the paper fails."""
    from .._scenario._check import check_scenario

    report = check_scenario(args.scenario)
    # each line escaped: names and descriptions from the file may hold control characters
    sys.stdout.write("".join(escape(line) + "\n" for line in report.lines))
    return EXIT_OK if report.ok else EXIT_ASSUMPTION


def cmd_init(args) -> int:
    """`mascot init`: write the template or a shipped scenario, atomically."""
    from .._errors import MascotError
    from .._io import write_file
    from .._scenario._templates import example_text

    text = example_text(args.example)
    target = Path(args.file)
    if target.is_dir():
        raise MascotError(f"{target}: is a folder; give the path of the scenario file to write")
    if target.exists() and not args.force:
        raise MascotError(f"{target}: exists; choose another name or pass --force to replace it")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise MascotError(f"{target}: the folder {parent} does not exist")
    try:
        write_file(target, text)
    except OSError as err:
        raise MascotError(f"{target}: cannot write: {err.strerror}") from None
    text = f"wrote {target} (from {args.example}); next: mascot check {target}"
    print(escape(text), file=sys.stderr)
    return EXIT_OK
