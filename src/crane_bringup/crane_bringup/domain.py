"""The ROS domain a graph runs on: the one the user set, or a free one, held for the run.

Two graphs on one domain mix their topics silently, so a graph claims its domain with a lock
file (``flock``, released by the kernel when the process ends, however it ends): the
``ROS_DOMAIN_ID`` of the environment when the user set one, and it is an error if another
graph of this machine holds it; otherwise the first free one of AUTO_DOMAINS. Nodes of other
programs on the domain are seen by the run's monitor, which stops the run naming them.
"""

import fcntl
import os
from pathlib import Path
import tempfile

from crane_bringup.errors import GraphError

AUTO_DOMAINS = range(10, 100)     # ROS 2 domain ids that are safe on Linux: 0-101


def _lock_path(domain_id: int) -> Path:
    return Path(tempfile.gettempdir()) / f'crane-ros-domain-{domain_id}.lock'


class DomainClaim:
    """A held ROS domain; ``release`` (or the process's end) frees it."""

    def __init__(self, domain_id: int, lock):
        self.domain_id = domain_id
        self._lock = lock

    def release(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None


def _try_lock(domain_id: int):
    """Return the locked file of ``domain_id``, or None if another process holds it."""
    lock = _lock_path(domain_id).open('a+')
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return None
    lock.truncate(0)
    lock.write(f'{os.getpid()}\n')
    lock.flush()
    return lock


def _holder(domain_id: int) -> str:
    try:
        return f'process {_lock_path(domain_id).read_text().strip()}'
    except OSError:
        return 'another process'


def environment_domain(default: int | None = None) -> int | None:
    """Return the ROS_DOMAIN_ID of the environment, ``default`` when it is unset.

    GraphError when it is set but is no ROS domain id.
    """
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return default
    if not text.isdigit() or not 0 <= int(text) <= 232:
        raise GraphError(f'ROS_DOMAIN_ID={text!r} is not a ROS domain id (0-232)')
    return int(text)


def claim_domain(requested: int | None = None) -> DomainClaim:
    """Claim ``requested``, else the environment's ROS_DOMAIN_ID, else a free domain.

    GraphError when the domain asked for is held by another graph, or when every one of
    AUTO_DOMAINS is.
    """
    if requested is None:
        requested = environment_domain()
    if requested is not None:
        lock = _try_lock(requested)
        if lock is None:
            raise GraphError(f'ROS_DOMAIN_ID={requested} is in use by another crane graph '
                             f'({_holder(requested)}): wait for it, set another '
                             'ROS_DOMAIN_ID, or unset it to have a free one picked')
        return DomainClaim(requested, lock)
    first = os.getpid() % len(AUTO_DOMAINS)
    for offset in range(len(AUTO_DOMAINS)):
        domain_id = AUTO_DOMAINS[(first + offset) % len(AUTO_DOMAINS)]
        lock = _try_lock(domain_id)
        if lock is not None:
            return DomainClaim(domain_id, lock)
    raise GraphError(f'every ROS domain {AUTO_DOMAINS.start}-{AUTO_DOMAINS.stop - 1} is in '
                     'use by a crane graph of this machine')
