"""The evaluation exception hierarchy: one ``EvalError`` base, one subclass per kind of failure."""

from __future__ import annotations


class EvalError(Exception):
    """Base class of every error raised by the evaluation metrics, rollout files and reports."""


class EvalInputError(EvalError, ValueError):
    """An array has the wrong shape, dtype or values for a metric (the message names what was expected)."""


class RolloutFileError(EvalError):
    """A rollout or reference-motion file is missing, malformed or inconsistent with its layout."""


class PolicySourceError(EvalError):
    """A policy path cannot be evaluated: unknown file type, or the backend it needs is not available."""
