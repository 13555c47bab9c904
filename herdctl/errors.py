"""Errors that herdctl raises for the user to read.

Every error names what is wrong and what is allowed; the CLI prints it as one line and exits non-zero.
"""

from __future__ import annotations


class HerdctlError(Exception):
    """Base class of the errors meant for a user (the CLI shows them without a traceback)."""


class ConfigError(HerdctlError, ValueError):
    """A configuration key is unknown, of the wrong type, or out of its allowed range."""
