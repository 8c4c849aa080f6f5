"""Hosts on one machine: network namespaces on a bridge, and the two-host check across them.

``./crane two-hosts`` (root; iproute2 and nftables) makes four namespaces on a private
subnet, each a host with its own address, all on a bridge in a fifth (so the machine's own
network is not touched):

- ``control``: the crane's estimator and controller (``./crane up --hardware``);
- ``drive``: the drive emulator (``./crane drive-emulator``);
- ``operator``: ``link_check`` (moves, a 2 s cut of the control-drive link during one);
- ``stranger``: on the same subnet and domain, but no named peer of the crane.

Each ROS process discovers its own host (LOCALHOST) and the peers its ROS_STATIC_PEERS names,
over UDP only (FASTDDS_BUILTIN_TRANSPORTS=UDPv4: the namespaces share the machine's shared
memory, which would carry data past a cut link). The control and drive hosts load the
firewall (``firewall.ruleset``) naming their peers. The stranger then probes the crane (it
must neither see its nodes nor reach its action server); once the control host names it too,
it probes again (it must see them and get a goal accepted): the firewall, not chance, kept
it out.
"""

from contextlib import contextmanager
from dataclasses import dataclass
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time as wall

from crane_bringup.errors import GraphError
from crane_bringup.firewall import allow_command, ruleset

HOSTS = ('control', 'drive', 'operator', 'stranger')
PEERS = {'control': ('drive', 'operator'), 'drive': ('control', 'operator'),
         'operator': ('control', 'drive'), 'stranger': ('control',)}
STOP_S = 10.0               # SIGTERM, then SIGKILL: Fast DDS sometimes hangs at a SIGTERM
CHECK_S = 300.0             # for link_check and each probe to finish
PROBE_S = 10.0              # a probe looks this long: discovery here takes 0.1-3 s
CUT_TABLE = 'crane_cut'


@dataclass
class Host:
    """A namespace: its name (``ip netns``), interface and address."""

    role: str
    namespace: str
    device: str
    address: str

    def ip(self, *arguments: str) -> None:
        run(['ip', '-n', self.namespace, *arguments])

    def argv(self, *arguments: str) -> list[str]:
        return ['ip', 'netns', 'exec', self.namespace, *arguments]


def run(argv: list[str], stdin: str | None = None) -> None:
    done = subprocess.run(argv, input=stdin, capture_output=True, text=True)
    if done.returncode:
        raise GraphError(f'{" ".join(argv)}: {done.stderr.strip() or done.returncode}')


def cut_rules(peer: str) -> str:
    """nftables: drop everything from and to ``peer`` (the link between two hosts)."""
    return (f'table inet {CUT_TABLE} {{\n'
            f'  chain input {{ type filter hook input priority filter; policy accept;'
            f' ip saddr {peer} drop; }}\n'
            f'  chain output {{ type filter hook output priority filter; policy accept;'
            f' ip daddr {peer} drop; }}\n'
            f'}}\n')


class Namespaces:
    """The hosts of HOSTS on a bridge; ``remove`` deletes every namespace (and its processes)."""

    def __init__(self, index: int, config_dir: Path):
        self.config_dir = config_dir
        self.prefix = f'crane{index}'
        self.switch = f'{self.prefix}-switch'
        self.hosts = {role: Host(role, f'{self.prefix}-{role}', f'eth{number}',
                                 f'10.213.{index}.{number + 1}')
                      for number, role in enumerate(HOSTS)}
        self.processes: list[subprocess.Popen] = []

    def create(self) -> None:
        self.remove()                       # what a killed run of the same index left
        run(['ip', 'netns', 'add', self.switch])
        run(['ip', '-n', self.switch, 'link', 'add', 'bridge', 'type', 'bridge'])
        run(['ip', '-n', self.switch, 'link', 'set', 'bridge', 'up'])
        for number, host in enumerate(self.hosts.values()):
            port = f'port{number}'
            run(['ip', 'netns', 'add', host.namespace])
            run(['ip', 'link', 'add', host.device, 'netns', host.namespace, 'type', 'veth',
                 'peer', 'name', port, 'netns', self.switch])
            run(['ip', '-n', self.switch, 'link', 'set', port, 'master', 'bridge', 'up'])
            host.ip('addr', 'add', f'{host.address}/24', 'dev', host.device)
            host.ip('link', 'set', host.device, 'up')
            host.ip('link', 'set', 'lo', 'up')

    def environment(self, role: str, domain_id: int) -> dict:
        peers = ';'.join(self.hosts[peer].address for peer in PEERS[role])
        return dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_STATIC_PEERS=peers,
                    CRANE_CONFIG_DIR=str(self.config_dir),
                    ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                    FASTDDS_BUILTIN_TRANSPORTS='UDPv4')

    def start(self, role: str, domain_id: int, log: Path, *arguments: str) -> subprocess.Popen:
        """Start ``python ARGUMENTS`` on the host ``role``, its output in ``log``."""
        with log.open('w') as out:
            process = subprocess.Popen(self.hosts[role].argv(sys.executable, *arguments),
                                       stdout=out, stderr=subprocess.STDOUT,
                                       env=self.environment(role, domain_id))
        self.processes.append(process)
        return process

    def call(self, role: str, domain_id: int, log: Path, *arguments: str) -> int:
        """Run ``python ARGUMENTS`` on ``role`` to its end (CHECK_S at most); its exit status."""
        process = self.start(role, domain_id, log, *arguments)
        try:
            return process.wait(CHECK_S)
        except subprocess.TimeoutExpired:
            raise GraphError(f'{" ".join(arguments)} on {role} ran over {CHECK_S:g} s; its '
                             f'log: {log}') from None

    def firewall(self, role: str, domain_id: int) -> None:
        peers = [self.hosts[peer].address for peer in PEERS[role]]
        run(self.hosts[role].argv('nft', '-f', '-'), ruleset(peers, domain_id))

    def stop(self) -> None:
        """Stop the processes, the last started first: SIGTERM, SIGKILL after STOP_S."""
        for process in reversed(self.processes):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
                try:
                    process.wait(STOP_S)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait()
        self.processes.clear()

    def remove(self) -> None:
        existing = subprocess.run(['ip', 'netns', 'list'], capture_output=True,
                                  text=True).stdout.split()
        for namespace in [self.switch, *(host.namespace for host in self.hosts.values())]:
            if namespace in existing:
                run(['ip', 'netns', 'delete', namespace])


@contextmanager
def namespaces(index: int, config_dir: Path):
    """Yield the Namespaces made for ``index`` (0-255); stopped and deleted after."""
    hosts = Namespaces(index, config_dir)
    try:
        hosts.create()
        yield hosts
    finally:
        hosts.stop()
        hosts.remove()


def probe(hosts: Namespaces, domain_id: int, out: Path, name: str) -> dict:
    """Probe the crane from the stranger; what it saw (``link_check.probe``)."""
    result = out / f'{name}.json'
    code = hosts.call('stranger', domain_id, out / f'{name}.log', '-m',
                      'crane_bringup.link_check', '--probe', str(PROBE_S), '--json', str(result))
    if code != 0:
        raise GraphError(f'the probe {name} failed ({code}): {out / f"{name}.log"}')
    return json.loads(result.read_text())


def two_hosts(out: Path, domain_id: int, config_dir: Path) -> dict:
    """Run the two-host check and the stranger's probes; return their figures.

    ``link`` is link_check's figures (its exit status in ``link_exit``), ``stranger`` the
    probe before the control host names it, ``named`` the one after.
    """
    out.mkdir(parents=True, exist_ok=True)
    with namespaces(domain_id, config_dir) as hosts:
        for role in ('control', 'drive'):
            hosts.firewall(role, domain_id)
        started_at = wall.time()
        hosts.start('control', domain_id, out / 'up.log', '-m', 'crane_bringup.cli', 'up',
                    '--hardware', '--out', str(out / 'up'))
        hosts.start('drive', domain_id, out / 'drive.log', '-m', 'crane_bringup.cli',
                    'drive-emulator', '--out', str(out / 'drive'))
        control, drive = hosts.hosts['control'], hosts.hosts['drive']
        cut_file = out / 'cut.nft'
        cut_file.write_text(cut_rules(control.address))
        link = out / 'link_check.json'
        code = hosts.call(
            'operator', domain_id, out / 'link_check.log', '-m', 'crane_bringup.link_check',
            '--cut', ' '.join(drive.argv('nft', '-f', str(cut_file))),
            '--restore', ' '.join(drive.argv('nft', 'delete', 'table', 'inet', CUT_TABLE)),
            '--started-at', repr(started_at), '--json', str(link))
        if not link.exists():
            raise GraphError(f'link_check wrote no figures ({code}): {out / "link_check.log"}')
        figures = {'link_exit': code, 'link': json.loads(link.read_text()),
                   'stranger': probe(hosts, domain_id, out, 'stranger')}
        run(control.argv(*allow_command(hosts.hosts['stranger'].address)))
        figures['named'] = probe(hosts, domain_id, out, 'named')
    return figures


def missed(figures: dict) -> list[str]:
    """Name every target the two-host figures miss (link_check's, and the stranger's)."""
    failures = list(figures['link']['failures'])
    stranger, named = figures['stranger'], figures['named']
    if stranger['nodes'] or stranger['action_server'] or stranger['goal_accepted']:
        failures.append(f'a host that is no named peer saw the crane: {stranger}')
    if not (named['action_server'] and named['goal_accepted']):
        failures.append(f'the stranger, once named, did not reach the crane: {named}')
    return failures


def format_probes(figures: dict) -> str:
    lines = []
    for name, said in (('not a named peer', 'stranger'), ('once named', 'named')):
        seen = figures[said]
        lines.append(f'stranger, {name}: nodes seen {seen["nodes"] or "none"}, action server '
                     f'{"found" if seen["action_server"] else "not found"}, goal '
                     f'{"accepted" if seen["goal_accepted"] else "not accepted"}')
    return '\n'.join(lines)
