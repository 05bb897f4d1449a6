"""`python -m mascot._cli`: the `mascot` command."""

from . import entry

entry()
