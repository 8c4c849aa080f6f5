"""Who may command the crane: an nftables rule set that opens its DDS ports to named peers only.

DDS has no authentication without DDS-Security, and the Fast DDS of the PyPI wheels is built
without it: any host that can send UDP to a participant's ports can discover it, read its
topics and send it goals (naming the crane in its own ROS_STATIC_PEERS is enough). So a
crane host closes its ROS domain's ports to everything but the peers it names. By the
DDS-RTPS well-known port mapping (PB = 7400, DG = 250: discovery and user traffic, multicast
and unicast, of every participant of domain D), domain D's participants listen on
7400 + 250 D + [0, 250); the rule set accepts those from the loopback and the peers and drops
them from anyone else. Other traffic is left alone. ``./crane firewall`` prints it for
``nft -f -``.
"""

import ipaddress

PORT_BASE = 7400            # PB of the RTPS port mapping
DOMAIN_GAIN = 250           # DG: the ports of one domain
TABLE = 'crane_dds'


def domain_ports(domain_id: int) -> tuple[int, int]:
    """Return the first and last UDP port of ``domain_id``'s participants."""
    first = PORT_BASE + DOMAIN_GAIN * domain_id
    return first, first + DOMAIN_GAIN - 1


def ruleset(peers: list[str], domain_id: int) -> str:
    """Return the rule set, table inet TABLE, that lets only ``peers`` (IPv4) in.

    ValueError names an address that is not one. Loading it again replaces the table.
    """
    addresses = [str(ipaddress.IPv4Address(peer)) for peer in peers]
    first, last = domain_ports(domain_id)
    elements = f' elements = {{ {", ".join(addresses)} }};' if addresses else ''
    return (f'table inet {TABLE}\n'
            f'delete table inet {TABLE}\n'
            f'table inet {TABLE} {{\n'
            f'  set peers {{ type ipv4_addr;{elements} }}\n'
            f'  chain input {{\n'
            f'    type filter hook input priority filter; policy accept;\n'
            f'    iif "lo" accept\n'
            f'    udp dport {first}-{last} ip saddr @peers accept\n'
            f'    udp dport {first}-{last} drop comment "ROS_DOMAIN_ID={domain_id}: peers only"\n'
            f'  }}\n'
            f'}}\n')


def allow_command(peer: str) -> list[str]:
    """Return the nft command that names one more peer in the loaded rule set."""
    return ['nft', 'add', 'element', 'inet', TABLE, 'peers',
            f'{{ {ipaddress.IPv4Address(peer)} }}']
