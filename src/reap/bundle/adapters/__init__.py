"""What each chapter's bundle needs that the others' do not: how its policy loads, what its
graph reads, its observation and action specs, and its simulated robot.

``adapter_for(chapter)`` returns the chapter's ``Adapter`` (``base.Adapter`` documents the
interface); ``reap.bundle.export`` and ``reap.bundle.verify`` do the rest the same way for
every chapter.
"""

from __future__ import annotations

from reap.bundle.adapters.base import Adapter, BundleExportError, Graph

SUPPORTED = ("ch4", "ch5", "ch6")


def adapter_for(chapter: str) -> Adapter:
    if chapter == "ch4":
        from reap.bundle.adapters.ch4 import Ch4Adapter

        return Ch4Adapter()
    if chapter == "ch5":
        from reap.bundle.adapters.ch5 import Ch5Adapter

        return Ch5Adapter()
    if chapter == "ch6":
        from reap.bundle.adapters.ch6 import Ch6Adapter

        return Ch6Adapter()
    raise BundleExportError(f"no bundles for {chapter!r} yet ({', '.join(SUPPORTED)})")


__all__ = ["SUPPORTED", "Adapter", "BundleExportError", "Graph", "adapter_for"]
