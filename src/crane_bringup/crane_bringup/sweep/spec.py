"""A sweep's specification (a YAML file) and the cases it stands for.

A spec names the controllers, the alphas (of the MPC and the open loop; the other controllers
have none), the scenarios, fixed ``--set`` overrides, a grid of configuration values (every
combination) and seeded random samples of others::

    controllers: [mpc, lqr]
    alphas: [0.01]
    scenarios: [nominal, random]
    set: [sensing.ideal=true]
    grid: {plant.m: [0.8, 1.025, 1.25], plant.l: {linspace: [0.5, 1.0, 3]}}
    random: {samples: 10, seed: 7,
             values: {disturbance.seed: {integers: [0, 1000000]}}}

The cases are every controller (with each alpha where it has one) x scenario x grid point x
random sample, in that order; a case is named by a hash of its inputs, so that a resumed
sweep knows which are done whatever their order.
"""

from dataclasses import dataclass
import hashlib
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, ValidationError

from crane_core.config import ConfigError, read_yaml
from crane_core.registry import CONTROLLER_NAMES

USES_ALPHA = ('mpc', 'open_loop')


class _Strict(BaseModel):
    model_config = ConfigDict(extra='forbid', frozen=True)


class Linspace(_Strict):
    """``{linspace: [first, last, count]}``: count evenly spaced values, both ends included."""

    linspace: tuple[float, float, int]

    def values(self) -> list[float]:
        first, last, count = self.linspace
        return [float(x) for x in np.linspace(first, last, count)]


class Uniform(_Strict):
    """``{uniform: [low, high]}``: a value drawn uniformly from [low, high)."""

    uniform: tuple[float, float]

    def draw(self, generator: np.random.Generator) -> float:
        return float(generator.uniform(*self.uniform))


class Integers(_Strict):
    """``{integers: [low, high]}``: a whole number drawn from [low, high)."""

    integers: tuple[int, int]

    def draw(self, generator: np.random.Generator) -> int:
        return int(generator.integers(*self.integers))


class RandomSamples(_Strict):
    """``samples`` draws of every key in ``values``, from one generator seeded ``seed``."""

    samples: int = Field(gt=0)
    seed: int = Field(ge=0)
    values: dict[str, Uniform | Integers | list[Any]]


class SweepSpec(_Strict):
    """What a sweep runs; see the module's docstring."""

    controllers: list[str] = Field(min_length=1)
    alphas: list[float] = [0.01]
    scenarios: list[str | None] = [None]
    set: list[str] = []
    grid: dict[str, Linspace | list[Any]] = {}
    random: RandomSamples | None = None

    @field_validator('controllers')
    @classmethod
    def _known(cls, names: list[str]) -> list[str]:
        unknown = [name for name in names if name not in CONTROLLER_NAMES]
        if unknown:
            raise ValueError(f'unknown controller {unknown[0]!r}: choose among '
                             f'{", ".join(CONTROLLER_NAMES)}')
        return names

    @field_validator('alphas')
    @classmethod
    def _weights(cls, alphas: list[float]) -> list[float]:
        if not alphas or not all(0.0 <= alpha <= 1.0 for alpha in alphas):
            raise ValueError('must be a non-empty list of values in [0, 1]')
        return alphas


@dataclass(frozen=True)
class Case:
    """One simulated move: a controller, its alpha (None: it has none), a scenario, values."""

    controller: str
    alpha: float | None
    scenario: str | None
    values: tuple[tuple[str, Any], ...]

    @property
    def case_id(self) -> str:
        text = json.dumps([self.controller, self.alpha, self.scenario, self.values])
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def overrides(self, fixed: list[str]) -> list[str]:
        """Return the ``--set`` overrides that make this case's configuration."""
        alpha = [] if self.alpha is None else [f'mpc.alpha={self.alpha!r}']
        return [*fixed, *alpha, *(f'{key}={json.dumps(value)}' for key, value in self.values)]


def load_spec(path: Path) -> SweepSpec:
    """Read and check a spec; a ConfigError names the file and the key of a bad value."""
    document = read_yaml(Path(path))
    try:
        return SweepSpec.model_validate(document)
    except ValidationError as error:
        first = error.errors()[0]
        key = '.'.join(str(part) for part in first['loc']) or '<file>'
        raise ConfigError(str(path), key, first['msg']) from None


def _random_points(samples: RandomSamples | None) -> list[dict[str, Any]]:
    if samples is None:
        return [{}]
    generator = np.random.default_rng(samples.seed)
    return [{key: (rule.draw(generator) if not isinstance(rule, list)
                   else rule[int(generator.integers(len(rule)))])
             for key, rule in samples.values.items()} for _ in range(samples.samples)]


def cases(spec: SweepSpec) -> list[Case]:
    """Return every case of the spec, in its order (see the module's docstring)."""
    runs = [(name, alpha) for name in spec.controllers
            for alpha in (spec.alphas if name in USES_ALPHA else [None])]
    axes = [rule.values() if isinstance(rule, Linspace) else rule
            for rule in spec.grid.values()]
    points = [dict(zip(spec.grid, point)) for point in itertools.product(*axes)]
    draws = _random_points(spec.random)
    return [Case(name, alpha, scenario, tuple({**point, **draw}.items()))
            for name, alpha in runs for scenario in spec.scenarios
            for point in points for draw in draws]
