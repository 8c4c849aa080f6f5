"""``./crane two-hosts`` (the crane across network namespaces) and ``./crane firewall``."""

import argparse
import os
from pathlib import Path

from crane_bringup import netns_hosts
from crane_bringup.cli.options import config_dir, out_destination
from crane_bringup.cli.output import error, write_json
from crane_bringup.domain import claim_domain, environment_domain
from crane_bringup.errors import GraphError
from crane_bringup.firewall import ruleset
from crane_bringup.link_check import format_figures


def handle_two_hosts(args: argparse.Namespace) -> int:
    if os.geteuid() != 0:
        error('two-hosts makes network namespaces: run it as root')
        return 1
    claim = claim_domain()
    try:
        figures = netns_hosts.two_hosts(Path(args.out), claim.domain_id, config_dir())
    except GraphError as failure:
        error(failure)
        return 1
    finally:
        claim.release()
    print(format_figures(figures['link']))
    print(netns_hosts.format_probes(figures))
    failures = netns_hosts.missed(figures)
    write_json(Path(args.out) / 'figures.json', figures)
    for failure in failures[len(figures['link']['failures']):]:
        print(f'target missed: {failure}')
    return 1 if failures else 0


def handle_firewall(args: argparse.Namespace) -> int:
    domain_id = args.domain if args.domain is not None else environment_domain(default=0)
    print(ruleset(args.peer, domain_id), end='')
    return 0


def register(commands) -> None:
    hosts = commands.add_parser('two-hosts', help='the crane across two hosts (network '
                                'namespaces, root): moves, a 2 s cut of the link, a stranger')
    hosts.add_argument('--out', default='out/two-hosts', help='logs and figures.json '
                       '(default out/two-hosts)')
    hosts.set_defaults(handler=handle_two_hosts, destinations=out_destination)
    firewall = commands.add_parser('firewall', help='print the nftables rule set that opens '
                                   "the crane's DDS ports to the named peers only")
    firewall.add_argument('--peer', action='append', default=[], metavar='ADDRESS',
                          help='an IPv4 address that may reach the crane (repeat for more)')
    firewall.add_argument('--domain', type=int, choices=range(0, 233), metavar='ID',
                          help="the ROS_DOMAIN_ID (default: the shell's, 0 when unset)")
    firewall.set_defaults(handler=handle_firewall)
