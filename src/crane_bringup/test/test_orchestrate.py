from pathlib import Path

import pytest
import yaml

from crane_bringup.errors import GraphError
from crane_bringup.run_parameters import params_file, RunOptions
from crane_core.config import dump_config, load_config, parse_config, read_config
from crane_ros.parameters import check_parameters_file

CONFIG = Path(__file__).resolve().parents[3] / 'config'


@pytest.fixture
def config():
    return load_config(CONFIG / 'crane.yaml')


def options(tmp_path, controller):
    return RunOptions(controller=controller, mode='lockstep', out=tmp_path, domain_id=42)


def test_parameters_are_written_the_ros_way(tmp_path, config):
    document = yaml.safe_load(params_file(options(tmp_path, 'eem'), config).read_text())
    shared = document['/**']['ros__parameters']
    assert shared == {'config_file': str((tmp_path / 'config.json').resolve())}
    plant = document['/**/crane_plant']['ros__parameters']
    assert plant['command_input'] == 'force' and plant['command_period'] == 0.005
    assert document['/**/crane_controller']['ros__parameters']['controller_type'] == 'eem'


def test_a_controller_faster_than_the_sensors_is_refused(tmp_path):
    config = load_config(CONFIG / 'crane.yaml', overrides=['sensing.period=0.01'])
    with pytest.raises(GraphError, match='sensing.period'):
        params_file(options(tmp_path, 'eem'), config)


@pytest.mark.parametrize('controller', ['mpc', 'eem', 'zvd'])
def test_the_run_parameters_are_what_the_nodes_declare(tmp_path, config, controller):
    run = options(tmp_path, controller)
    run.bag = tmp_path / 'bag'
    check_parameters_file(params_file(run, config))


def test_the_nodes_and_the_bag_get_the_configuration_as_loaded(tmp_path):
    config = load_config(CONFIG / 'crane.yaml', [CONFIG / 'scenarios' / 'rope_change.yaml'],
                         ['limits.a_max=0.15'])
    run = options(tmp_path, 'mpc')
    run.bag = tmp_path / 'bag'
    document = yaml.safe_load(params_file(run, config).read_text())
    resolved = Path(document['/**']['ros__parameters']['config_file'])
    assert read_config(resolved) == config and resolved.read_text() == dump_config(config)
    recorded = document['/**/crane_recorder']['ros__parameters']['config_yaml']
    assert parse_config(recorded, 'bag') == config
