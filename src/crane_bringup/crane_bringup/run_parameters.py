"""What a run's nodes are given: their names, the run's options, the parameters files.

The configuration, loaded and checked once by the command, goes to every node as one
resolved file (``DIR/config.json``, ``crane_core.config.dump_config``) named by the
``config_file`` parameter; the run's other parameters go in ``DIR/params.yaml``, in the
ros__parameters layout. The recorder keeps the same text in the bag.
"""

from dataclasses import dataclass
from pathlib import Path

import yaml

from crane_bringup.errors import GraphError
from crane_core.config import CraneConfig, dump_config
from crane_core.registry import make_controller
from crane_ros.topics import RECORDED_IN_HARDWARE_MODE

NODES = ('plant_node', 'sensor_node', 'estimator_node', 'controller_node')
# hardware mode: the drive (a real one, or the emulator) publishes measurements and takes
# the commands, on the host clock
HARDWARE_NODES = ('estimator_node', 'controller_node')
DRIVE_EMULATOR = 'drive_emulator_node'
CONTROLLER = 'controller_node'  # stopped first: at SIGINT it brings the crane to rest
RECORDER = 'recorder_node'      # optional: the run goes on without it; stopped last
# each process's console_script of crane_ros (setup.py), which is also its node's name
EXECUTABLES = {'plant_node': 'crane_plant', 'sensor_node': 'crane_sensors',
               'estimator_node': 'crane_estimator', 'controller_node': 'crane_controller',
               RECORDER: 'crane_recorder', DRIVE_EMULATOR: 'crane_drive_emulator'}


@dataclass
class RunOptions:
    """How to run a graph; its configuration is the CraneConfig that goes with them."""

    controller: str
    mode: str
    out: Path
    domain_id: int | None = None    # None: the environment's ROS_DOMAIN_ID, or a free one
    bag: Path | None = None         # record the run into this bag directory
    namespace: str = ''             # the crane's namespace, as /crane1 ('': the root)
    hardware: bool = False          # against a drive's topics: no plant, no sensor node
    profile: Path | None = None     # each node writes its CPU profile here (ProfiledNode)

    @property
    def nodes(self) -> tuple[str, ...]:
        return (HARDWARE_NODES if self.hardware else NODES) + ((RECORDER,) if self.bag else ())


def node_key(name: str) -> str:
    """Key a node's section of a parameters file so that it matches in any namespace."""
    return f'/**/{name}'


def params_file(options: RunOptions, config: CraneConfig) -> Path:
    """Write OUT/config.json and the run's parameters (ros__parameters layout); return the latter.

    The nodes read the configuration from config.json and never from the layers it was
    loaded from: the command checked it once, and a scenario edited since does not creep in.
    """
    controller = make_controller(options.controller, config)
    period, kind = controller.period, controller.command_kind
    sensed = period / config.sensing.period
    if abs(sensed - round(sensed)) > 1e-9:
        raise GraphError(f'{options.controller} runs every {period} s, which is not a whole '
                         f'number of sensing.period = {config.sensing.period} s: the graph '
                         f'steps on the sensor samples')
    options.out.mkdir(parents=True, exist_ok=True)
    resolved = options.out / 'config.json'
    resolved.write_text(dump_config(config))
    shared = {'config_file': str(resolved.resolve())}
    nodes = {
        'crane_plant': {'mode': options.mode, 'command_period': period, 'command_input': kind},
        'crane_estimator': {'command_period': period,
                            'wait_for_commands': options.mode == 'lockstep'},
        'crane_controller': {'mode': options.mode, 'controller_type': options.controller,
                             'alpha': config.mpc.alpha, 'command_period': period},
    }
    if options.bag:
        nodes['crane_recorder'] = {
            'bag': str(options.bag.resolve()), 'mode': options.mode,
            'controller_type': options.controller,
            'config_yaml': dump_config(config)}
        if options.hardware:
            nodes['crane_recorder']['topics'] = RECORDED_IN_HARDWARE_MODE
    document = {'/**': {'ros__parameters': shared},
                **{node_key(name): {'ros__parameters': values} for name, values in nodes.items()}}
    path = options.out / 'params.yaml'
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path
