"""Progress bars of the long commands: on stderr with the time left, silent off a terminal.

Piped output and the tests see nothing of them; lines a command prints meanwhile go above
the bar (``say``).
"""

from contextlib import contextmanager
import sys
import threading
from typing import Callable, Iterable, TypeVar

from tqdm import tqdm

Item = TypeVar('Item')
POLL_S = 0.1
FOLLOWED = '{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} {unit} [{elapsed}<{remaining}]'


def shown() -> bool:
    """Whether a bar is drawn: stderr is a terminal."""
    return sys.stderr.isatty()


def bar(items: Iterable[Item], description: str, total: int | None = None,
        unit: str = 'it') -> Iterable[Item]:
    """Iterate ``items`` under a bar on stderr (count, elapsed, time left)."""
    return tqdm(items, desc=description, total=total, unit=unit, file=sys.stderr,
                disable=not shown(), leave=False, dynamic_ncols=True)


@contextmanager
def following(description: str, total: float, unit: str, done: Callable[[], float]):
    """Show ``done()`` of ``total`` under a bar, polled every POLL_S, while the block runs."""
    if not shown():
        yield
        return
    shown_bar = tqdm(desc=description, total=total, unit=unit, file=sys.stderr, leave=False,
                     dynamic_ncols=True, bar_format=FOLLOWED)
    finished = threading.Event()

    def poll() -> None:
        while not finished.wait(POLL_S):
            shown_bar.n = min(total, max(0.0, done()))
            shown_bar.refresh()
    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        yield
    finally:
        finished.set()
        poller.join()
        shown_bar.close()


def say(text: str) -> None:
    """Print a line on stdout above any bar, flushed (a reader of the pipe sees it now)."""
    tqdm.write(text, file=sys.stdout)
    sys.stdout.flush()
