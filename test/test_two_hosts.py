"""Two hosts as network namespaces: the crane's control and drive hosts, an operator, a stranger.

``./crane two-hosts`` as a test (``netns_hosts.two_hosts``): real DDS discovery between
namespaces on a bridge, over UDP, each host naming its peers and closing its DDS ports to
everyone else. Needs root, iproute2 and nftables (``./crane test`` installs nftables).
"""

import os
from pathlib import Path
import shutil

from crane_bringup.firewall import domain_ports, ruleset
from crane_bringup.hardware_bench import POSITION_TARGET_M
from crane_bringup.netns_hosts import missed, two_hosts

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def test_the_firewall_opens_the_domains_ports_to_the_named_peers_only():
    first, last = domain_ports(3)
    assert (first, last) == (7400 + 3 * 250, 7400 + 4 * 250 - 1)   # RTPS's PB + DG d
    rules = ruleset(['10.0.0.2', '10.0.0.3'], 3)
    assert f'udp dport {first}-{last} ip saddr @peers accept' in rules
    assert rules.index('@peers accept') < rules.index(f'{first}-{last} drop')
    assert 'elements = { 10.0.0.2, 10.0.0.3 }' in rules


def test_a_crane_across_two_hosts_moves_rides_out_a_cut_link_and_lets_no_stranger_in(
        tmp_path, domain_id):
    assert os.geteuid() == 0 and shutil.which('nft'), \
        'network namespaces and nftables need root and nft (./crane test installs nftables)'
    figures = two_hosts(tmp_path, domain_id, CONFIG)
    link = figures['link']
    assert missed(figures) == [], (figures, tmp_path)
    assert figures['link_exit'] == 0
    for move in link['moves']:                      # before the cut and after it
        assert move['success'] and abs(move['position_error_m']) <= POSITION_TARGET_M
    cut, limits = link['cut'], link['limits']
    assert abs(cut['speed_at_cut_mps']) > 0.03                  # it was moving when cut
    assert cut['at_rest_after_s'] <= limits['estimate_timeout'] \
        + limits['limits.v_max'] / limits['limits.a_max']
    assert 'stale estimate' in cut['move_reason'] and cut['drive_command_timeouts'] >= 1
    assert cut['latest_applied_late_ms'] <= 1e3 * limits['command_timeout_s']
    assert figures['stranger'] == {'nodes': [], 'action_server': False, 'goal_accepted': False}
    assert figures['named']['action_server'] and figures['named']['goal_accepted']
    assert 'crane_controller' in figures['named']['nodes']
