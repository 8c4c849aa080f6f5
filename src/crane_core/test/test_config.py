from pathlib import Path

import pytest
import yaml

from crane_core.config import (config_document, ConfigError, dump_config, load_config,
                               parse_config, parse_override, read_config)


def test_defaults_are_the_papers(config):
    plant = config.plant
    assert (plant.M, plant.m, plant.l, plant.g) == (7, 1.025, 0.75, 9.8)
    assert (config.friction.f_r0, config.friction.k_p, config.friction.k_r,
            config.friction.xi) == (4.4, 0.05, 0.45, 0.01)
    assert (config.limits.v_max, config.limits.a_max) == (0.4, 0.2)
    assert config.limits.theta_max == pytest.approx(5.0 * 3.141592653589793 / 180.0)
    assert (config.task.p_d, config.task.T) == (0.6, 7.0)
    assert config.control_moves == 70 and config.timing.samples_per_control == 200


def write_variant(tmp_path: Path, base: Path, change) -> Path:
    document = yaml.safe_load(base.read_text())
    change(document)
    path = tmp_path / 'crane.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


def set_value(section, key, value):
    def change(document):
        document[section][key] = value
    return change


def delete_value(section, key):
    def change(document):
        del document[section][key]
    return change


def add_section(document):
    document['plnt'] = {'M': 1.0}


def list_section(document):
    document['plant'] = [1, 2]


BAD_FILES = [
    (set_value('plant', 'Mass', 7.0), 'plant.Mass', 'unknown key'),
    (add_section, 'plnt', 'unknown section'),
    (list_section, 'plant', 'must be a mapping'),
    (delete_value('friction', 'xi'), 'friction.xi', 'missing'),
    (set_value('plant', 'M', 'heavy'), 'plant.M', 'must be a number'),
    (set_value('plant', 'm', True), 'plant.m', 'must be a number'),
    (set_value('plant', 'l', float('nan')), 'plant.l', 'must be finite'),
    (set_value('limits', 'v_max', float('inf')), 'limits.v_max', 'must be finite'),
    (set_value('plant', 'M', -7.0), 'plant.M', 'must be > 0'),
    (set_value('plant', 'l', 0.0), 'plant.l', 'must be > 0'),
    (set_value('friction', 'k_r', -0.1), 'friction.k_r', 'must be >= 0'),
    (set_value('limits', 'theta_max', 2.0), 'limits.theta_max', 'must be in (0, pi/2)'),
    (set_value('timing', 't_0', 0.0), 'timing.t_0', 'must be > 0'),
    (set_value('timing', 't_c', 0.1234), 'timing.t_c', 'whole multiple of timing.t_0'),
    (set_value('task', 'T', 7.05), 'task.T', 'whole multiple of timing.t_c'),
    (set_value('disturbance', 'kind', 'gust'), 'disturbance.kind', 'must be one of'),
    (set_value('disturbance', 'seed', 1.5), 'disturbance.seed', 'whole number'),
    (set_value('disturbance', 'window_end', 0.5), 'disturbance.window_end', 'must be after'),
    (set_value('metrics', 'residual_window', 8.0), 'metrics.residual_window', 'must not exceed'),
    (set_value('sensing', 'parameter_changes', 'guessed'), 'sensing.parameter_changes',
     'must be one of'),
    (set_value('mpc', 'alpha', 1.5), 'mpc.alpha', 'must be in [0, 1]'),
    (set_value('mpc', 'max_iterations', 0), 'mpc.max_iterations', 'must be > 0'),
]


@pytest.mark.parametrize('change, key, reason', BAD_FILES, ids=[b[1] for b in BAD_FILES])
def test_bad_file_is_rejected_naming_file_and_key(tmp_path, base_config, change, key, reason):
    path = write_variant(tmp_path, base_config, change)
    with pytest.raises(ConfigError) as raised:
        load_config(path)
    assert raised.value.source == str(path)
    assert raised.value.key == key
    assert reason in raised.value.reason
    assert str(path) in str(raised.value) and key in str(raised.value)


@pytest.mark.parametrize('changes, key', [
    ('{time: 1.0}', 'changes[0]'),
    ('{time: 1.0, rope: 1.0}', 'changes[0]'),
    ('{time: 1.0, l: -1.0}', 'changes[0].l'),
    ('{time: -1.0, m: 1.2}', 'changes[0].time'),
    ('{time: .nan, m: 1.2}', 'changes[0].time'),
])
def test_bad_parameter_change_is_rejected(tmp_path, base_config, changes, key):
    overlay = tmp_path / 'scenario.yaml'
    overlay.write_text(f'changes: [{changes}]\n')
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, [overlay])
    assert (raised.value.source, raised.value.key) == (str(overlay), key)


def test_overlay_and_override_layers(tmp_path, base_config):
    overlay = tmp_path / 'rope.yaml'
    overlay.write_text('plant: {l: 1.0}\nchanges: [{time: 4.0, m: 1.2}, {time: 1.0, l: 2.0}]\n')
    config = load_config(base_config, [overlay], ['plant.l=0.5', 'task.p_d=1.5'])
    assert config.plant.l == 0.5 and config.task.p_d == 1.5 and config.plant.M == 7.0
    assert [(c.time, c.name, c.value) for c in config.changes] == [(1.0, 'l', 2.0),
                                                                   (4.0, 'm', 1.2)]


def test_bad_override_names_set(base_config):
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, overrides=['plant.M=0'])
    assert (raised.value.source, raised.value.key) == ('--set', 'plant.M')
    with pytest.raises(ConfigError) as raised:
        parse_override('plantM')
    assert raised.value.source == '--set'
    with pytest.raises(ConfigError, match='unknown section'):
        load_config(base_config, overrides=['drive.gain=1'])


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match='cannot be read'):
        load_config(tmp_path / 'missing.yaml')
    broken = tmp_path / 'broken.yaml'
    broken.write_text('plant: {M: [1,\n')
    with pytest.raises(ConfigError, match='not valid YAML') as raised:
        load_config(broken)
    assert raised.value.source == str(broken)


def test_a_config_document_loads_back_to_the_same_config(tmp_path, base_config):
    scenario = base_config.parent / 'scenarios' / 'rope_change.yaml'
    config = load_config(base_config, [scenario], ['mpc.alpha=0.5', 'plant.M=20'])
    path = tmp_path / 'resolved.yaml'
    path.write_text(yaml.safe_dump(config_document(config)))
    assert load_config(path) == config
    assert load_config(path) != load_config(base_config)
    resolved = tmp_path / 'config.json'
    resolved.write_text(dump_config(config))
    assert read_config(resolved) == config
    # a bag recorded before the JSON keeps a crane.yaml-layout YAML document
    assert parse_config(path.read_text(), 'bag') == config


@pytest.mark.parametrize('overlay_text, key, reason', [
    ('limits: {a_max: -1}\n', 'limits.a_max', 'must be > 0, got -1.0'),
    ('plant: {Mass: 7.0}\n', 'plant.Mass', 'unknown key (known: M, m, l, g)'),
    ('mpc: {solver: qpoases}\n', 'mpc.solver', "must be one of ('osqp', 'daqp'), got 'qpoases'"),
    ('sensing: {ideal: yes please}\n', 'sensing.ideal', "must be true or false, got 'yes please'"),
    ('wind: {speed: 3.0}\n', 'wind', 'unknown section'),
])
def test_a_bad_overlay_value_names_the_overlay_and_the_key(tmp_path, base_config, overlay_text,
                                                           key, reason):
    overlay = tmp_path / 'scenario.yaml'
    overlay.write_text(overlay_text)
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, [overlay])
    assert (raised.value.source, raised.value.key) == (str(overlay), key)
    assert str(raised.value).startswith(f'{overlay}: {key}: {reason}')


@pytest.mark.parametrize('override, key, reason', [
    ('plant.M=heavy', 'plant.M', "must be a number, got 'heavy'"),
    ('mpc.max_iterations=2.5', 'mpc.max_iterations', 'must be a whole number, got 2.5'),
    ('limits.amax=0.1', 'limits.amax', 'unknown key'),
    ('limits.a_max=-1', 'limits.a_max', 'must be > 0, got -1.0'),
])
def test_a_bad_set_names_set_and_the_key(base_config, override, key, reason):
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, overrides=[override])
    assert (raised.value.source, raised.value.key) == ('--set', key)
    assert raised.value.reason.startswith(reason)


def test_a_bad_resolved_file_names_the_file_and_the_key(tmp_path, base_config):
    text = dump_config(load_config(base_config))
    resolved = tmp_path / 'config.json'
    for change, key in ((('"a_max": 0.2', '"a_max": -1'), 'limits.a_max'),
                        (('"a_max": 0.2', '"a_max": 0.2, "jerk": 1'), 'limits.jerk'),
                        (('"T": 7.0', '"T": 7.05'), 'task.T')):
        resolved.write_text(text.replace(*change))
        with pytest.raises(ConfigError) as raised:
            read_config(resolved)
        assert (raised.value.source, raised.value.key) == (str(resolved), key)


@pytest.mark.parametrize('scenario, overrides, blamed, other', [
    ('', ['task.T=0.5'], ('--set', 'task.T'), ('metrics.residual_window', 'base')),
    ('task: {T: 0.5}\n', [], ('scenario', 'task.T'), ('metrics.residual_window', 'base')),
    ('task: {T: 0.5}\n', ['metrics.residual_window=1'], ('--set', 'metrics.residual_window'),
     ('task.T', 'scenario')),
    ('', ['timing.t_0=0.03'], ('--set', 'timing.t_0'), ('timing.t_c', 'base')),
    ('sensing: {period: 0.05}\n', ['timing.t_c=0.14'], ('--set', 'timing.t_c'),
     ('sensing.period', 'scenario')),
    ('', ['disturbance.window_start=5'], ('--set', 'disturbance.window_start'),
     ('disturbance.window_end', 'base')),
])
def test_keys_that_disagree_blame_the_one_set_last_and_name_the_other(
        tmp_path, base_config, scenario, overrides, blamed, other):
    overlay = tmp_path / 'scenario.yaml'
    overlay.write_text(scenario or '{}\n')
    sources = {'--set': '--set', 'scenario': str(overlay), 'base': str(base_config)}
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, [overlay], overrides)
    assert (raised.value.source, raised.value.key) == (sources[blamed[0]], blamed[1])
    assert f'{other[0]} = ' in raised.value.reason
    assert f'({sources[other[1]]})' in raised.value.reason


RK4_LIMIT_CASE = ['timing.t_0=0.5', 'timing.t_c=0.5', 'sensing.period=0.5', 'plant.l=0.29']


@pytest.mark.parametrize('overrides, key, words', [
    (['plant.l=1e300'], 'plant.l', ('m l^2 overflows', 'plant.m = ')),
    (['limits.v_max=1e300'], 'limits.v_max', ('overflows', 'plant.M = ', 'plant.m = ')),
    (['plant.l=1e-6'], 'plant.l', ('two periods of timing.t_c', 'plant.g = ', 'timing.t_c = ')),
    (['plant.g=1e300'], 'plant.g', ('two periods of timing.t_c', 'plant.l = ')),
    (['timing.t_c=1'], 'timing.t_c', ('two periods of timing.t_c', 'plant.l = ', 'plant.g = ')),
    (['baselines.lqr_period=1'], 'baselines.lqr_period', ('two periods of baselines.lqr_period',)),
    (RK4_LIMIT_CASE, 'plant.l', ('integrates the swing unstably', 'timing.t_0 = ')),
])
def test_values_that_leave_the_model_meaningless_are_rejected(base_config, overrides, key,
                                                              words):
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, overrides=overrides)
    assert (raised.value.source, raised.value.key) == ('--set', key)
    assert all(word in raised.value.reason for word in words)
    assert f'({base_config})' in raised.value.reason


def test_a_parameter_step_is_checked_as_the_crane_it_makes(tmp_path, base_config):
    overlay = tmp_path / 'short_rope.yaml'
    overlay.write_text('changes: [{time: 1.0, l: 1.0e-6}]\n')
    with pytest.raises(ConfigError) as raised:
        load_config(base_config, [overlay])
    assert (raised.value.source, raised.value.key) == (str(overlay), 'changes[0].l')
