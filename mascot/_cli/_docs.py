"""`mascot docs`: print the installed copy of a document of the repository's `docs/` folder."""

from __future__ import annotations

import os
import sys
from importlib import resources

from ._common import EXIT_OK

# name -> file in the package's `_docs/` folder (a copy of `docs/<file>`), in reading order
DOCUMENTS = {
    "scenario": "scenario.md",
    "outputs": "outputs.md",
    "compare": "compare.md",
    "sweep": "sweep.md",
    "algorithm": "algorithm.md",
    "design": "design.md",
}


def add_parsers(sub) -> None:
    """Add the `docs` command to the subparsers `sub`."""
    d = sub.add_parser(
        "docs",
        help="print an installed document: the scenario file reference, what a run writes, "
        "sweep files, the algorithm as implemented, the design of the engine",
    )
    d.add_argument(
        "name", nargs="?", metavar="NAME", help=f"one of {', '.join(DOCUMENTS)}; none: list them"
    )
    d.set_defaults(handler=cmd_docs)


def document_text(name: str) -> str:
    """The text of the installed document `name` (a key of `DOCUMENTS`).

    Raises [`mascot.MascotError`][] for an unknown name or a document that is not installed.
    """
    from .._errors import MascotError

    if name not in DOCUMENTS:
        raise MascotError(f"docs: unknown document {name!r}; one of {', '.join(DOCUMENTS)}")
    try:
        return (resources.files("mascot") / "_docs" / DOCUMENTS[name]).read_text(encoding="utf-8")
    except OSError as err:
        raise MascotError(f"docs: {name}: the document is not installed ({err.strerror})") from None


def _title(text: str) -> str:
    """The first Markdown heading of `text`, without its `#`."""
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""


def cmd_docs(args) -> int:
    """`mascot docs NAME`: the document on stdout; `mascot docs`: the list of documents."""
    if args.name is None:
        width = max(map(len, DOCUMENTS))
        lines = [f"  {name:<{width}}  {_title(document_text(name))}" for name in DOCUMENTS]
        text = "mascot docs NAME prints one of:\n" + "\n".join(lines) + "\n"
    else:
        text = document_text(args.name)
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader stopped early (`mascot docs scenario | head`)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return EXIT_OK
