"""Where a command will write, checked before it starts anything.

A move of the node graph takes a minute with its set-up, a reproduction half a minute: an
``--out`` that names a file, or a ``--bag`` in a directory nobody can write, used to fail
with a traceback at the end (or to record nothing for the whole move). Every command lists
its destinations; each is checked here first, and a bad one is a ConfigError naming the
option and the path. Nothing is created by the check.
"""

from dataclasses import dataclass
from pathlib import Path
import tempfile

from crane_core.config import ConfigError


@dataclass(frozen=True)
class Destination:
    """A place a command writes: the option that named it, its path, a directory or a file."""

    option: str
    path: Path
    directory: bool = True


def nearest_existing(path: Path) -> Path:
    """Return ``path`` or its nearest ancestor that exists (what ``mkdir -p`` would start from)."""
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_writable(destination: Destination) -> None:
    """Raise ConfigError unless the command can create or replace ``destination``.

    An existing path must be of the kind the command writes; a new one must have a directory
    as its nearest existing ancestor. That directory (or the existing file) is then opened
    for writing, as the command will: root writes through permission bits, but not on a
    read-only file system, and the check then says so.
    """
    path = destination.path
    existing = nearest_existing(path)
    if existing == path and path.is_dir() != destination.directory:
        wanted, found = ('a directory', 'a file') if destination.directory else ('a file',
                                                                                 'a directory')
        raise ConfigError(destination.option, str(path), f'is {found}, not {wanted}')
    if existing != path and not existing.is_dir():
        raise ConfigError(destination.option, str(path),
                          f'cannot be created: {existing} is a file, not a directory')
    try:
        if existing.is_dir():
            tempfile.TemporaryFile(dir=existing).close()
        else:
            existing.open('a').close()          # appends nothing: the file stays as it is
    except OSError as error:
        raise ConfigError(destination.option, str(path),
                          f'cannot be written: {existing}: {error.strerror}') from None
