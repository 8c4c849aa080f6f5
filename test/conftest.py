"""Graph tests' shared parts: a free ROS domain per graph, the config, a short move.

Each graph claims a free domain itself (``claim_domain``: a lock per domain), so the tests
ignore a ROS_DOMAIN_ID of the shell: with it, every graph of the session would ask for the
same domain. The tests of a user-set domain set it for the process they start.
"""

import os
from pathlib import Path

import pytest

from crane_bringup.domain import claim_domain
from crane_bringup.orchestrate import Graph
from crane_bringup.run_parameters import RunOptions
from crane_core.config import load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
os.environ.pop('ROS_DOMAIN_ID', None)


@pytest.fixture
def short_move():
    """Override 0.2 m in 3 s and half a second of hold: a move, but not the paper's."""
    return ('task.T=3', 'task.p_d=0.2', 'metrics.residual_window=1', 'metrics.hold_window=0.5')


@pytest.fixture
def graph(tmp_path):
    """Return a function that builds a Graph (not yet started) on a private domain."""
    def build(*overrides, mode='lockstep', controller='mpc', scenario=None, bag=None,
              out=tmp_path, nodes_yaml=CONFIG / 'nodes.yaml', namespace=''):
        scenario_file = CONFIG / 'scenarios' / f'{scenario}.yaml' if scenario else None
        config = load_config(CONFIG / 'crane.yaml', [scenario_file] if scenario else [],
                             list(overrides))
        options = RunOptions(controller=controller, mode=mode, out=out, bag=bag,
                             namespace=namespace)
        return config, Graph(options, config, nodes_yaml)
    return build


@pytest.fixture
def domain_id():
    """Return a ROS_DOMAIN_ID that no other graph uses while the test runs."""
    claim = claim_domain()
    yield claim.domain_id
    claim.release()
