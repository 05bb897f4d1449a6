"""`mascot docs`: the installed documents are the repository's `docs/*.md`, and the package
docstring lists every public name."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import mascot
from mascot._cli import main
from mascot._cli._docs import DOCUMENTS

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_every_document_of_the_repository_is_installed():
    assert sorted(DOCUMENTS.values()) == sorted(p.name for p in DOCS.glob("*.md"))


@pytest.mark.parametrize("name", list(DOCUMENTS))
def test_docs_prints_the_repository_file(name, capsys):
    assert main(["docs", name]) == 0
    out, err = capsys.readouterr()
    assert out == (DOCS / f"{name}.md").read_text(encoding="utf-8") and err == ""


def test_docs_without_a_name_lists_every_document(capsys):
    assert main(["docs"]) == 0
    out = capsys.readouterr().out
    listed = [line.split()[0] for line in out.splitlines()[1:]]
    assert listed == list(DOCUMENTS)
    for name in DOCUMENTS:  # each with the first heading of its file
        heading = (DOCS / f"{name}.md").read_text(encoding="utf-8").splitlines()[0]
        assert heading.lstrip("#").strip() in out


def test_unknown_document_is_one_line_and_exit_2(capsys):
    assert main(["docs", "nonsense"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    assert "'nonsense'" in err and ", ".join(DOCUMENTS) in err


def test_the_template_names_the_command():
    from mascot._scenario._templates import example_text

    assert "mascot docs scenario" in example_text("custom")


def test_the_package_docstring_lists_every_public_name():
    public = {name for name in vars(mascot) if not name.startswith("_")} | {"__version__"}
    listed = set(re.findall(r"`(\w+)`", mascot.__doc__))
    assert public <= listed, sorted(public - listed)
    assert listed - {"m"} <= public, sorted(listed - {"m"} - public)
