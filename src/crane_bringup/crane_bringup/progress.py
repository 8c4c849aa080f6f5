"""Progress bars of the long commands: on stderr with the time left, silent off a terminal.

Piped output and the tests see nothing of them; lines a command prints meanwhile go above
the bar (``say``).
"""

import sys
from typing import Iterable, TypeVar

from tqdm import tqdm

Item = TypeVar('Item')


def shown() -> bool:
    """Whether a bar is drawn: stderr is a terminal."""
    return sys.stderr.isatty()


def bar(items: Iterable[Item], description: str, total: int | None = None,
        unit: str = 'it') -> Iterable[Item]:
    """Iterate ``items`` under a bar on stderr (count, elapsed, time left)."""
    return tqdm(items, desc=description, total=total, unit=unit, file=sys.stderr,
                disable=not shown(), leave=False, dynamic_ncols=True)


def say(text: str) -> None:
    """Print a line on stdout above any bar, flushed (a reader of the pipe sees it now)."""
    tqdm.write(text, file=sys.stdout)
    sys.stdout.flush()
