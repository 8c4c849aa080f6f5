"""``./crane tune``'s work: each energy law's gains tuned in turn, under a progress bar."""

from typing import Iterator

from crane_bringup.progress import bar
from crane_core import gain_tuning
from crane_core.config import CraneConfig

LAWS = tuple(gain_tuning.TUNED_GAINS)
HEADER = (f'# ./crane tune: fastest arrival on the nominal task with the swing within '
          f'{gain_tuning.SWING_FRACTION:g} theta_max, Nelder-Mead, {gain_tuning.RUNS} runs '
          f'per law (crane_core/gain_tuning.py)')


def tune(config: CraneConfig, laws: list[str]) -> Iterator[tuple[str, float, dict]]:
    """Tune each law in turn (crane_core.gain_tuning); yield it, its cost [s], its gains."""
    for law in bar(laws, 'tune', unit='law'):
        gains = gain_tuning.tune(config, law)
        yield law, gain_tuning.cost(config, law, gains), gains
