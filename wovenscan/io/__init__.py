"""Scan I/O: one format registry, the :class:`Scan` data object, scene manifests."""

from .scan import Scan  # noqa: F401
