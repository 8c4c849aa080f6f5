"""The command line behind ``./crane``: one module per verb, each registering its parser.

A verb's module has a handler of a few lines over functions that tests call directly; the
options the verbs share are in ``options``. Configuration comes from ``config/crane.yaml``
(``CRANE_CONFIG_DIR``, which ``./crane`` sets), scenario files in ``config/scenarios/`` and
``--set section.key=value``.
"""

import argparse
import os
import signal
import sys

from crane_bag.metadata import BagError
from crane_bringup.cli import (bag, bench, clients, faults, fuzz, hosts, replay, report,
                               reproduce, run, service, simulate, soak, sweep, tune)
from crane_bringup.destinations import check_writable
from crane_core.config import ConfigError
from crane_core.controller import InfeasibleTaskError

# in the order of ./crane help
REGISTRATIONS = (run.register_demo, simulate.register, run.register, reproduce.register,
                 bench.register, bag.register, replay.register, clients.register,
                 report.register, faults.register, fuzz.register, soak.register,
                 service.register, clients.register_service_clients, hosts.register,
                 sweep.register, tune.register)


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog='./crane', description='The overhead crane stack.')
    commands = top.add_subparsers(dest='command', metavar='COMMAND')
    commands.add_parser('help', help='show this help')
    commands.add_parser('test', help='run every test and linter (handled by ./crane itself)')
    for register in REGISTRATIONS:
        register(commands)
    return top


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status. No traceback reaches the user.

    Bad input is one line on stderr and status 2, before anything starts; a reader that
    stops early (``./crane bag info BAG | head -1``) ends the command quietly, as it ends
    cat, with the status of a process stopped by SIGPIPE.
    """
    try:
        status = run_command(argv)
        sys.stdout.flush()                  # a closed pipe shows here, not at the exit
        return status
    except BrokenPipeError:
        discard_output()
        return 128 + signal.SIGPIPE


def discard_output() -> None:
    """Point stdout and stderr at /dev/null: Python flushes them again at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    for stream in (sys.stdout, sys.stderr):
        try:
            os.dup2(devnull, stream.fileno())
        except (AttributeError, OSError, ValueError):     # not a file (pytest's capture)
            pass
    os.close(devnull)


def run_command(argv: list[str] | None) -> int:
    """Parse, check every place the command writes, run it; bad input is status 2."""
    cli = parser()
    args = cli.parse_args(argv)
    if not hasattr(args, 'handler'):
        cli.print_help()
        return 0
    try:
        for destination in getattr(args, 'destinations', lambda _: [])(args):
            check_writable(destination)
        return args.handler(args)
    except (ConfigError, InfeasibleTaskError, BagError, ValueError) as error:
        print(f'crane: {error}', file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise
    except OSError as error:            # what the checks could not foresee: a full disk
        print(f'crane: {error.filename or "I/O"}: {error.strerror or error}', file=sys.stderr)
        return 1
