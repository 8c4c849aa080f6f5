"""A parameters file is checked against the nodes' declarations, and a node refuses it cleanly."""

import os
from pathlib import Path
import subprocess
import sys

import pytest

from crane_core.config import ConfigError, dump_config, load_config
from crane_ros.parameters import check_parameters_file, NODE_PARAMETERS

CONFIG = Path(__file__).resolve().parents[3] / 'config'
CONTROLLER = '/**/crane_controller'


def controller_file(tmp_path: Path, body: str) -> Path:
    """Write a parameters file whose controller section is ``body`` (indented YAML)."""
    path = tmp_path / 'nodes.yaml'
    path.write_text(f'{CONTROLLER}:\n{body}')
    return path


@pytest.mark.parametrize('node', [None, *NODE_PARAMETERS])
def test_the_repositorys_nodes_yaml_is_what_the_nodes_declare(node):
    check_parameters_file(CONFIG / 'nodes.yaml', node)


BAD_CONTROLLER_SECTIONS = [
    ('  ros__parameters:\n    estimate_timeout: 20.0\n', 'estimate_timeout', 'must be in'),
    ('  ros__parameters:\n    estimate_timeout: fast\n', 'estimate_timeout', 'floating-point'),
    ('  ros__parameters:\n    estimate_timeout: 1\n', 'estimate_timeout', 'floating-point'),
    ('  ros__parameters:\n    controller_type: pid\n', 'controller_type', 'must be one of'),
    ('  ros__parameters:\n    estimate_timout: 0.3\n', 'estimate_timout', 'no such parameter'),
    ('  estimate_timeout: 0.3\n', 'estimate_timeout', 'outside the ros__parameters layout'),
]


@pytest.mark.parametrize('body, parameter, reason', BAD_CONTROLLER_SECTIONS,
                         ids=[reason for _, _, reason in BAD_CONTROLLER_SECTIONS])
@pytest.mark.parametrize('node', [None, 'crane_controller'])
def test_a_bad_value_names_the_file_the_node_and_the_parameter(tmp_path, node, body,
                                                               parameter, reason):
    path = controller_file(tmp_path, body)
    with pytest.raises(ConfigError) as raised:
        check_parameters_file(path, node)
    assert (raised.value.source, raised.value.key) == (f'{path}: {CONTROLLER}', parameter)
    assert reason in raised.value.reason


def test_a_section_is_checked_only_for_the_node_it_names(tmp_path):
    path = controller_file(tmp_path, '  ros__parameters:\n    estimate_timeout: 20.0\n')
    check_parameters_file(path, 'crane_plant')        # the plant does not read it


@pytest.mark.parametrize('text, key', [
    ('/**/crane_contoller:\n  ros__parameters:\n    alpha: 0.5\n', '/**/crane_contoller'),
    ('/**:\n  ros__parameters:\n    bogus: 1\n', 'bogus'),
    ('/**/crane_recorder:\n  ros__parameters:\n    niceness: 40\n', 'niceness'),
    ('/**/crane_plant: {ros__parameters: {command_timeout: [1, 2.0\n', '<file>'),
])
def test_every_node_is_checked_before_a_run(tmp_path, text, key):
    path = tmp_path / 'nodes.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as raised:
        check_parameters_file(path)
    assert raised.value.key == key and str(path) in str(raised.value)


def run_controller_node(*ros_arguments: str, config_file: Path = CONFIG / 'crane.yaml'
                        ) -> subprocess.CompletedProcess:
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.run(
        [sys.executable, '-m', 'crane_ros.controller_node', '--ros-args', *ros_arguments,
         '-p', f'config_file:={config_file}'],
        capture_output=True, text=True, env=environment, timeout=60)


@pytest.mark.parametrize('body, parameter', [
    ('  ros__parameters:\n    estimate_timeout: 20.0\n', 'estimate_timeout'),
    ('  ros__parameters:\n    estimate_timeout: fast\n', 'estimate_timeout'),
    ('  estimate_timeout: 0.3\n', 'estimate_timeout'),
    ('  ros__parameters:\n    estimate_timeout: [0.3\n', '<file>'),
], ids=['out of range', 'a string', 'no ros__parameters', 'not YAML'])
def test_a_node_given_a_bad_file_says_why_in_one_line_and_exits_2(tmp_path, body, parameter):
    path = controller_file(tmp_path, body)
    finished = run_controller_node('--params-file', str(path))
    assert finished.returncode == 2
    assert len(finished.stderr.splitlines()) == 1 and 'Traceback' not in finished.stderr
    assert str(path) in finished.stderr and f': {parameter}: ' in finished.stderr
    assert finished.stderr.startswith('crane_controller: ')


def test_a_node_refuses_a_command_line_value_out_of_range_in_one_line():
    finished = run_controller_node('-p', 'estimate_timeout:=20.0')
    assert finished.returncode == 2
    assert 'Traceback' not in finished.stderr and 'estimate_timeout' in finished.stderr
    assert finished.stderr.startswith('crane_controller: ')


@pytest.mark.parametrize('change, key', [
    (('"a_max": 0.2', '"a_max": -1.0'), 'limits.a_max'),
    (('"seed": 1', '"seed": "one"'), 'disturbance.seed'),
], ids=['out of range', 'wrong type'])
def test_a_node_given_a_bad_resolved_configuration_names_the_file_and_key_and_exits_2(
        tmp_path, change, key):
    resolved = tmp_path / 'config.json'
    resolved.write_text(dump_config(load_config(CONFIG / 'crane.yaml')).replace(*change))
    finished = run_controller_node(config_file=resolved)
    assert finished.returncode == 2
    assert len(finished.stderr.splitlines()) == 1 and 'Traceback' not in finished.stderr
    assert finished.stderr.startswith(f'crane_controller: {resolved}: {key}: must be ')
