"""Commands stamped with the instant they are for: the drive's queue, and how late they came.

A controller that prepares its commands (``timing.prepare_ahead``) sends each one before its
instant; the drive holds it until the instant and applies it there. A command from an instant
replaces every queued one from that instant on, as a new plan does (the estimator's
``CommandedAccelerations`` keeps the same rule), and a repeat of a queued one changes
nothing. A command that comes after its instant acts
at once.
"""

import numpy as np


class StampedCommands:
    """The queue of a drive: (instant [plant sample], value), in the order of the instants."""

    def __init__(self):
        self._queued: list[tuple[int, float]] = []

    def add(self, instant: int, value: float) -> None:
        """Queue ``value`` for plant sample ``instant``; it replaces the queued ones from there.

        A repeat of a queued command changes nothing: the commands after it stay.
        """
        if (instant, value) in self._queued:
            return
        while self._queued and self._queued[-1][0] >= instant:
            self._queued.pop()
        self._queued.append((instant, value))

    def waiting_at(self, sample: int) -> bool:
        """Whether the next queued command is for ``sample`` (a lockstep plant's instant)."""
        return bool(self._queued) and self._queued[0][0] == sample

    def next_instant(self) -> int | None:
        """Return the instant of the next queued command, or None when none is queued."""
        return self._queued[0][0] if self._queued else None

    def due(self, sample: int) -> float | None:
        """Take the commands due at ``sample``; return the latest of them, or None."""
        value = None
        while self._queued and self._queued[0][0] <= sample:
            value = self._queued.pop(0)[1]
        return value


class CommandLateness:
    """How long after its instant each command arrived [ms] (negative: that much early)."""

    def __init__(self, kept: int = 10_000):
        self._kept = kept
        self._instants: list[int] = []
        self._lateness_ms: list[float] = []

    def add(self, instant: int, lateness_ms: float) -> None:
        """Record that the command for plant sample ``instant`` came ``lateness_ms`` late."""
        self._instants.append(instant)
        self._lateness_ms.append(lateness_ms)
        if len(self._instants) > 2 * self._kept:
            del self._instants[:-self._kept], self._lateness_ms[:-self._kept]

    def summary(self, start: int, end: int) -> dict:
        """Return how late the commands for instants in [start, end] came, and how many late.

        ``command_lateness_p50_ms``, ``_p99_ms`` and ``_max_ms`` (None without commands);
        ``late_commands``: the commands that came after their instant (a deadline missed).
        """
        instants = np.asarray(self._instants)
        lateness = np.asarray(self._lateness_ms)[(instants >= start) & (instants <= end)]
        found = lateness.size > 0
        return {'command_lateness_p50_ms': float(np.percentile(lateness, 50)) if found else None,
                'command_lateness_p99_ms': float(np.percentile(lateness, 99)) if found else None,
                'command_lateness_max_ms': float(np.max(lateness)) if found else None,
                'late_commands': int(np.sum(lateness > 0.0))}
