"""herdctl: an experiment manager for multi-drone cattle herding with reinforcement learning.

Layers, each depending only on those above it: ``world`` (cattle, drones, scenarios), ``metrics``, ``env``,
``control``, ``train``, ``evaluate``, ``tracking``, ``report``, and ``cli`` on top.
"""

from herdctl._version import __version__

__all__ = ["__version__"]
