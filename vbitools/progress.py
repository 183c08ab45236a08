"""Progress of long steps (tuning, searches, windows), reported to whoever listens.

A long computation deep inside vbitools (a likelihood search, the windows of
a moving-horizon estimator) calls :func:`report` with the name of its stage
and the fraction done.  Nothing happens unless a caller listens: the command
line installs a listener that draws a progress line on a terminal; a Python
user may install one of their own::

    from vbitools.progress import listening

    with listening(lambda stage, fraction: print(f"{stage}: {100 * fraction:.0f} %")):
        outcome = run_estimation("paper-two-axle")

The listener is held in a :class:`contextvars.ContextVar`, so threads and
asynchronous tasks each see their own.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from contextvars import ContextVar

__all__ = ["Listener", "listening", "report"]

#: ``listener(stage, fraction)``: ``stage`` names the step (e.g. ``"tuning"``),
#: ``fraction`` is the part of it done, 0-1.
Listener = Callable[[str, float], None]

_LISTENER: ContextVar[Listener | None] = ContextVar("vbitools_progress_listener", default=None)


@contextlib.contextmanager
def listening(listener: Listener | None) -> Iterator[None]:
    """Send the :func:`report` calls made inside the ``with`` block to ``listener``.

    Parameters
    ----------
    listener : callable or None
        ``listener(stage, fraction)``; None silences reports inside the block.
    """
    token = _LISTENER.set(listener)
    try:
        yield
    finally:
        _LISTENER.reset(token)


def report(stage: str, fraction: float) -> None:
    """Tell the current listener, if any, that ``stage`` is ``fraction`` (0-1) done."""
    listener = _LISTENER.get()
    if listener is not None:
        listener(stage, min(max(float(fraction), 0.0), 1.0))
