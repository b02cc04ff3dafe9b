"""Progress bars for long work (tuning, evaluation, many episodes), drawn with tqdm."""

from __future__ import annotations

import sys
import threading
from typing import Any

from tqdm import tqdm

__all__ = ["progress_bar"]


class _TickingBar(tqdm):
    """A bar redrawn every second, so that its clock runs through long single steps."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._stop = threading.Event()
        if not self.disable:
            threading.Thread(target=self._tick, daemon=True).start()

    def _tick(self) -> None:
        while not self._stop.wait(1.0):
            self.refresh()

    def close(self) -> None:
        if hasattr(self, "_stop"):
            self._stop.set()
        super().close()


def progress_bar(
    total: int | None, desc: str = "", enabled: bool = True, *, ticking: bool = False, **kwargs: Any
) -> tqdm:
    """A tqdm bar on stderr; silent when ``enabled`` is false or stderr is not a terminal.

    Use it as a context manager and call ``.update(n)``; a disabled bar accepts the same
    calls and draws nothing, so callers need no branches. ``ticking``: redraw every second
    (for work in a few long steps, whose elapsed time should still move).
    """
    shown = enabled and sys.stderr.isatty()
    cls = _TickingBar if ticking else tqdm
    return cls(total=total, desc=desc, disable=not shown, file=sys.stderr, leave=True, **kwargs)
