"""What the fault rows share: the bench that builds their graphs, a row's checks, the moves.

A row (``crane_bringup.faults``) starts the real node processes (or ``./crane run`` itself)
in a folder of its own, injects its fault and checks what must be true afterwards.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
from typing import Callable

import numpy as np

from crane_bringup.orchestrate import Graph
from crane_bringup.run_parameters import RunOptions
from crane_core.config import CraneConfig, load_config

SHORT_MOVE = ('task.T=3', 'task.p_d=0.2', 'metrics.residual_window=1', 'metrics.hold_window=0.5')
LONGER_MOVE = ('task.T=5', 'task.p_d=0.4', 'metrics.residual_window=1',
               'metrics.hold_window=0.5')
DECELERATION_MARGIN = 1.05      # the drive tracks a_max to a few percent on the nonlinear crane
WATCH_S = 60.0                  # the longest a row waits for something it expects


@dataclass
class Check:
    """One thing that must be true after a fault, and what was seen."""

    must: str
    seen: str
    ok: bool


@dataclass
class Outcome:
    """A row's checks, and what data the fault cost."""

    checks: list[Check] = field(default_factory=list)
    lost: str = 'nothing'

    def check(self, must: str, seen, ok: bool) -> None:
        self.checks.append(Check(must, str(seen), bool(ok)))

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(check.ok for check in self.checks)


@dataclass(frozen=True)
class Fault:
    name: str
    mode: str
    injected: str
    run: Callable[['Bench'], Outcome]


class Bench:
    """Builds graphs (and ``./crane run`` processes) for the rows, each in a folder of its own."""

    def __init__(self, config_dir: Path, out: Path):
        self.config_dir, self.out = config_dir, out

    def folder(self, name: str) -> Path:
        """Return the row's folder, emptied: a row starts from nothing, as a run does."""
        folder = self.out / name
        shutil.rmtree(folder, ignore_errors=True)
        return folder

    def config(self, *overrides: str) -> CraneConfig:
        return load_config(self.config_dir / 'crane.yaml', [], list(overrides))

    def graph(self, name: str, *overrides: str, mode: str = 'lockstep',
              controller: str = 'mpc', bag: bool = False) -> Graph:
        out = self.folder(name)
        options = RunOptions(controller=controller, mode=mode, out=out,
                             bag=out / 'bag' if bag else None)
        return Graph(options, self.config(*overrides), self.config_dir / 'nodes.yaml')

    def crane_run(self, name: str, *arguments: str,
                  domain_id: int | None = None) -> subprocess.Popen:
        """Start ``./crane run`` as a user does (SIGINT at its default, a foreground job)."""
        environment = dict(os.environ, CRANE_CONFIG_DIR=str(self.config_dir))
        environment.pop('ROS_DOMAIN_ID', None)
        if domain_id is not None:
            environment['ROS_DOMAIN_ID'] = str(domain_id)
        return subprocess.Popen(
            [sys.executable, '-m', 'crane_bringup.cli', 'run', *arguments,
             '--out', str(self.folder(name))], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True, env=environment,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def into_the_move(graph: Graph, seconds: float) -> int:
    """Connect, send the configured goal, wait ``seconds`` into the move; return its start."""
    graph.wait_connected()
    start = graph.start_move()
    graph.monitor.wait_sample(start + round(seconds / graph.config.timing.t_0), WATCH_S,
                              graph.check_alive)
    return start


def largest_deceleration(time: np.ndarray, speed: np.ndarray) -> float:
    """Largest |dv/dt| [m/s^2] of the trolley over samples of time [s] and speed [m/s]."""
    return float(np.max(np.abs(np.diff(speed) / np.diff(time)))) if len(time) > 1 else 0.0


def check_rest(outcome: Outcome, graph: Graph, trajectory) -> None:
    """Check the crane at rest when it was stopped, braked within a_max, within v_max."""
    config, states = graph.config, trajectory.state
    outcome.check('the trolley at rest (|v| <= 1 mm/s) when the run ends', graph.rest,
                  graph.rest is not None and graph.rest.startswith('at rest'))
    deceleration = largest_deceleration(trajectory.time, states[:, 1])
    outcome.check(f'|dv/dt| <= a_max = {config.limits.a_max} m/s^2',
                  f'{deceleration:.3g} m/s^2',
                  deceleration <= DECELERATION_MARGIN * config.limits.a_max)
    speed = float(np.max(np.abs(states[:, 1])))
    outcome.check(f'|v| <= v_max = {config.limits.v_max} m/s', f'{speed:.3g} m/s',
                  speed <= config.limits.v_max)


def completes(outcome: Outcome, metrics: dict) -> None:
    outcome.check('the move meets its terminal constraints',
                  f'p(T) = {metrics["final_position_m"]:.4f} m, v(T) = '
                  f'{metrics["final_velocity_mps"]:.2g} m/s', metrics['terminal_met'])
