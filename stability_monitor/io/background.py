"""One job at a time in a thread, in order: a file's writes while its caller goes on."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class InOrder:
    """Run jobs in one thread, one at a time, at most one in flight.

    For work that releases the GIL (compression, a compiled kernel, a file's writes): on
    two cores the caller goes on meanwhile. :meth:`submit` waits for the job before the
    one it hands over, so memory is bounded and the order kept; a job's error is raised
    by the next :meth:`submit`, :meth:`wait` or :meth:`close`, once.

    Args:
        name: The thread's name prefix.
    """

    def __init__(self, name: str) -> None:
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self._in_flight: Future[None] | None = None

    def submit(self, job: Callable[..., None], *args: Any) -> None:
        """Run ``job(*args)`` in the thread, after the job in flight."""
        self.wait()
        self._in_flight = self._worker.submit(job, *args)

    def wait(self) -> None:
        """Wait for the job in flight (its error, if any, is raised here)."""
        in_flight, self._in_flight = self._in_flight, None
        if in_flight is not None:
            in_flight.result()

    def close(self) -> None:
        """Wait for the job in flight, then end the thread (even if the job failed)."""
        try:
            self.wait()
        finally:
            self._worker.shutdown(wait=True)
