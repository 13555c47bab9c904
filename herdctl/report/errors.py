"""Errors of the report layer: inputs that are missing, empty or damaged, and renders that cannot be made.

Each names the folder or file that is wrong, what is wrong with it, and what was expected.
"""

from __future__ import annotations

from herdctl.errors import HerdctlError


class ReportError(HerdctlError):
    """Base class of the report layer's errors."""


class ReportInputError(ReportError):
    """A folder given to the report is missing, of an unknown kind, or holds a damaged file."""


class EmptyInputError(ReportInputError):
    """A run or evaluation folder holds nothing to report: no metrics, no episodes."""


class RenderError(ReportError):
    """An episode cannot be rendered: it has no recorded scene, or the output format cannot be written."""
