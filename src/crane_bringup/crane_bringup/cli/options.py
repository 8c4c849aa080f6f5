"""What the verbs share: the configuration they load, their common options, where they write.

``--set``, ``--alpha`` (checked where it is declared), ``--scenario``, ``--out``, the run's
bag, and each verb's destinations, which ``main`` checks before the verb starts.
"""

import argparse
import os
from pathlib import Path

from rclpy.exceptions import InvalidNamespaceException
from rclpy.validate_namespace import validate_namespace

from crane_bringup.destinations import Destination
from crane_core.config import ConfigError, CraneConfig, load_config


def config_dir() -> Path:
    return Path(os.environ.get('CRANE_CONFIG_DIR', 'config'))


def scenario_path(name: str) -> Path:
    """Resolve a scenario given by name (a file in config/scenarios/) or by path."""
    candidate = Path(name)
    if candidate.suffix in ('.yaml', '.yml') or candidate.exists():
        return candidate
    known = sorted(path.stem for path in (config_dir() / 'scenarios').glob('*.yaml'))
    if name not in known:
        raise ConfigError('--scenario', name, f'unknown scenario (known: {", ".join(known)}; '
                          f'or give a YAML file)')
    return config_dir() / 'scenarios' / f'{name}.yaml'


def load(scenario: str | None, overrides: list[str]) -> CraneConfig:
    overlays = [scenario_path(scenario)] if scenario else []
    return load_config(config_dir() / 'crane.yaml', overlays, overrides)


def with_alpha(args: argparse.Namespace) -> list[str]:
    """Return the --set overrides, with --alpha (when given) as mpc.alpha."""
    return [*args.set, *([f'mpc.alpha={args.alpha}'] if args.alpha is not None else [])]


def alpha_value(text: str) -> float:
    """Return --alpha as a number in [0, 1] (argparse reports the reason otherwise)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'must be a number in [0, 1], got {text!r}') from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f'must be in [0, 1], got {value}')
    return value


def valid_namespace(namespace: str) -> str:
    """Return ``namespace`` if ROS 2 takes it ('' for the root); ConfigError saying why not."""
    if namespace:
        try:
            validate_namespace(namespace)
        except InvalidNamespaceException as error:
            reason = str(error).splitlines()[0].removeprefix('Invalid namespace: ')
            raise ConfigError('--namespace', namespace, reason) from None
    return namespace


def add_set_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--set', action='append', default=[], metavar='SECTION.KEY=VALUE',
                        help='override one configuration value (repeatable)')


def add_out_option(parser: argparse.ArgumentParser, out: str, what: str = '') -> None:
    parser.add_argument('--out', default=out,
                        help=f'output directory{what} (default {out})')


def add_run_options(parser: argparse.ArgumentParser, out: str) -> None:
    parser.add_argument('--scenario', help='a name in config/scenarios/ or a YAML file')
    parser.add_argument('--alpha', type=alpha_value,
                        help='weight of energy against max swing in J, eq. (27) (mpc.alpha)')
    add_set_option(parser)
    add_out_option(parser, out)


def add_bag_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--bag', help='record into this bag directory, which must not exist '
                        "(default: OUT/bag, replacing the last run's)")
    parser.add_argument('--no-bag', action='store_true', help='do not record')


def bag_of(args: argparse.Namespace) -> Path | None:
    """Return the bag a graph run records into: --bag, else OUT/bag; None with --no-bag."""
    return None if args.no_bag else Path(args.bag) if args.bag else Path(args.out) / 'bag'


def out_destination(args: argparse.Namespace) -> list[Destination]:
    return [Destination('--out', Path(args.out))]


def json_destination(args: argparse.Namespace) -> list[Destination]:
    return [Destination('--json', Path(args.json), directory=False)] if args.json else []


def json_and_out(args: argparse.Namespace) -> list[Destination]:
    return [*json_destination(args), *out_destination(args)]
