"""Progress bars for long work (tuning, evaluation, many episodes), drawn with tqdm."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm

__all__ = ["progress_bar"]


def progress_bar(total: int | None, desc: str = "", enabled: bool = True, **kwargs: Any) -> tqdm:
    """A tqdm bar on stderr; silent when ``enabled`` is false or stderr is not a terminal.

    Use it as a context manager and call ``.update(n)``; a disabled bar accepts the same
    calls and draws nothing, so callers need no branches.
    """
    shown = enabled and sys.stderr.isatty()
    return tqdm(total=total, desc=desc, disable=not shown, file=sys.stderr, leave=False, **kwargs)
