"""Write-behind: block k is written in a background thread while block k+1 is solved.

The batch kernels (numba, ``nogil``) and pyarrow's Parquet / CSV writers release
the GIL, so on two cores writing hides behind solving.  The guarantees of a
serial sweep hold:

- blocks are written one at a time, whole, in the order they were submitted (one
  thread, a FIFO queue);
- at most ``depth`` blocks wait (memory bounded by the block size, never by the
  table);
- signals go to the main thread only (Python's rule), so a write in the thread
  is never cut in half by SIGINT / SIGTERM; :meth:`WriteBehind.close` waits until
  every submitted block is written and joins the thread, before the caller keeps
  ``<out>.partial`` or renames the output into place;
- an error in the thread stops it (later blocks are dropped, not written) and is
  raised in the main thread by the next :meth:`~WriteBehind.submit` or by
  :meth:`~WriteBehind.close`: an ``OSError`` or an Arrow error as a
  :class:`~footqp.sweep.SweepError` naming the output, a footqp error as it is.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from .errors import SweepError, write_error

__all__ = ["WriteBehind"]

_STOP = object()


class WriteBehind:
    """Calls ``write(block)`` for every submitted block, in order, in one background thread.

    Parameters
    ----------
    write
        Writes one block (the table writer's ``write``).
    what
        The output, for error messages.
    depth
        Blocks that may wait while one is being written (``submit`` blocks beyond).
    """

    def __init__(self, write: Callable[[object], None], what: str, depth: int = 1):
        self._write = write
        self._what = what
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="footqp-sweep-writer",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            if self._error is not None:
                continue  # a write failed: the blocks after it are not written
            try:
                self._write(item)
            except BaseException as exc:  # raised in the main thread by submit / close
                self._error = exc

    def _raise(self) -> None:
        exc = self._error
        if exc is None:
            return
        err = write_error(self._what, exc)
        if err is exc:
            raise exc
        raise err from exc

    def submit(self, block) -> None:
        """Queue a block (waits while ``depth`` blocks are waiting); raises a write error."""
        if self._closed:
            raise SweepError("the writer thread is closed")
        self._raise()
        self._queue.put(block)

    def close(self) -> None:
        """Wait until every submitted block is written and the thread has ended.

        Raises the error of a failed write (after the thread has ended).  Safe to call
        again; a signal handler that raises while this waits leaves the thread running,
        so callers hold signals (or ignore them) around it.
        """
        if not self._closed:
            self._queue.put(_STOP)
            self._closed = True
        self._thread.join()
        self._raise()
