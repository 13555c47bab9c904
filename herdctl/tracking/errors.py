"""Errors of the tracking layer: run folders and MCAP logs.

Each names the path that is wrong, what is wrong with it, and what was expected.
"""

from __future__ import annotations

from herdctl.errors import HerdctlError


class TrackingError(HerdctlError):
    """Base class of the tracking layer's errors."""


class RunFolderError(TrackingError):
    """A run folder is missing, is not a run, has a damaged manifest, or was asked for a bad transition."""


class McapLogError(TrackingError):
    """An MCAP log cannot be written or read: not an MCAP file, a bad topic or message, a closed writer."""
