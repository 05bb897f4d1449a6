"""Exceptions raised by mascot. Every message names the argument, the value received and what
would be valid."""

from __future__ import annotations


class MascotError(ValueError):
    """Base class of every error mascot raises on bad input or a failed run."""


class TopologyError(MascotError):
    """The communication graph is invalid or violates the spanning-tree condition of Theorem 1."""


class ModelError(MascotError):
    """An agent model is malformed (orders, dimensions, gains)."""


class DesignError(MascotError):
    """A design constant is invalid (for example the lambda polynomial has a root that is not
    negative real)."""


class ScenarioError(MascotError):
    """A scenario file is invalid. The message names the file and the key path."""


class DivergenceError(MascotError):
    """A simulation diverged: non-finite values, step-size collapse, or too many steps."""
