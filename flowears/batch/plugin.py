"""The Dask worker plugin of a batch (a module of its own: it needs ``distributed`` to import)."""

from __future__ import annotations

from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin


class WarmUp(WorkerPlugin):
    """Import the framework, the block library and the evaluation once per worker process (restarted ones
    too), so that a run's wall and CPU time are the run's, not the imports'."""

    name = "flowears-warm-up"

    def setup(self, worker: Any) -> None:
        import flowears.cli  # noqa: F401
        import flowears.evaluate.core  # noqa: F401
        from flowears.registry import library_blocks

        library_blocks()
        try:
            import pystoi  # noqa: F401  (scoring imports it on first use)
        except ImportError:
            pass
