"""Hosts of their own (``ringfence run --hosts netns``): the plan, pure.

Every process of a run (the world, each robot) gets a Linux network namespace of its own, a
"host", joined by a veth pair to a bridge in a namespace the run owns, the *hub*. This module
only says what to make and which commands make it: names, addresses, links, the rules of the
impairments; :mod:`ringfence.hosts` runs the commands, and :mod:`ringfence.relay` is the delay.

- **Names**: every namespace is ``rfn-<run id>-<host>`` (``hub``, ``world``, ``r<k>``); every
  interface lives inside one of them (``eth0`` in a host, ``h-<host>`` and ``br0`` in the hub),
  created there directly, never in the machine's own namespace, so deleting a run's namespaces
  removes every link it made. The run id in the names is what finds a killed run's leftovers.
- **Addresses**: ``10.201.0.0/24`` inside the run's namespaces only (each run has its own hub,
  so runs never see each other): the hub ``.1`` on the bridge, the world ``.2``, robot ``k``
  ``.(10 + k)``. A host has its address as a /32 and reaches the others through the hub, never
  straight over the bridge. The hub has no link out: nothing reaches outside the machine.
- **Delay**: in the hub every TCP connection is redirected (``iptables -t nat ... REDIRECT``) to
  the run's relay, which reads where it was going (``SO_ORIGINAL_DST``), connects there and
  passes the bytes on after each link's delay (a delaying TCP relay: the kernel here has no
  ``netem``). The processes connect to each other's real addresses, gossip included.
- **Loss and partitions**: ``iptables`` DROP rules on the first leg of each connection (the
  connecting host to the hub), both ways, matched by the pair of hosts: in the hub's ``INPUT``
  by source and original destination (conntrack), in the connecting host's ``INPUT`` by the
  peer's address (the relay's answers carry it, un-NATed). Loss is ``-m statistic --mode
  random --probability P``; a partition is the same rules without the statistic.
"""

from __future__ import annotations

import ipaddress
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from runtime.session import Endpoints, ring_endpoints

PREFIX = "rfn-"
SUBNET = ipaddress.ip_network("10.201.0.0/24")
HUB = "hub"
WORLD = "world"
BRIDGE = "br0"
ZENOH_PORT = 7447  # every host listens here (each host has its own ports)
RELAY_PORT = 7000  # the relay in the hub
LOCK_DIR = "/run/ringfence/netns"  # a lock per live run (flock: a SIGKILL frees it)
MAX_ROBOTS = 240
IPT = "iptables"
CHAIN = "RFLINK"  # the run's DROP rules, in each namespace's filter table
COUNT = "RFCOUNT"  # an empty chain: a jump to it counts the packets a loss rule draws from


@dataclass(frozen=True)
class Impairment:
    """One link's impairment, each direction: ``delay_ms ± jitter_ms`` (uniform), ``loss``
    (a fraction of the packets of each direction dropped)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0

    def __post_init__(self) -> None:
        if self.delay_ms < 0 or self.jitter_ms < 0 or self.jitter_ms > self.delay_ms:
            raise ValueError(f"need 0 <= jitter <= delay, got {self.delay_ms} ± {self.jitter_ms}")
        if not 0 <= self.loss < 1:
            raise ValueError(f"loss must be in [0, 1), got {self.loss}")


@dataclass(frozen=True)
class Partition:
    """From mission time ``start`` for ``duration`` s the hosts of ``side`` and those of
    ``other`` hear nothing of each other; ``other`` None: every robot not in ``side``. The
    world is the physics, not a radio: it stays linked to every robot unless a side names it."""

    side: frozenset[str]
    start: float
    duration: float
    other: frozenset[str] | None = None

    @property
    def end(self) -> float:
        return self.start + self.duration

    def cut(self, hosts: Sequence[str]) -> list[tuple[str, str]]:
        """The pairs of ``hosts`` this partition cuts."""
        other = (self.other if self.other is not None
                 else frozenset(h for h in hosts if h != WORLD) - self.side)
        return [(a, b) for a in sorted(self.side) for b in sorted(other) if a != b]

    @classmethod
    def parse(cls, text: str) -> Partition:
        """``HOSTS@T+D`` (those robots from the other robots) or ``HOSTS-HOSTS@T+D`` (the
        hosts of one side from those of the other); hosts ``world`` or robot ids,
        comma-separated: ``3,4@10+5``, ``world-2@12+2``."""
        m = re.fullmatch(r"([\w,]+)(?:-([\w,]+))?@([0-9.]+)\+([0-9.]+)", text.strip())
        if not m:
            raise ValueError(f"{text!r}: expected HOSTS[-HOSTS]@T+D, e.g. 3,4@10+5 or "
                             "world-2@12+2")

        def hosts(group: str) -> frozenset[str]:
            return frozenset(h if h == WORLD else robot_host(int(h)) for h in group.split(",")
                             if h)

        side = hosts(m.group(1))
        other = None if m.group(2) is None else hosts(m.group(2))
        start, duration = float(m.group(3)), float(m.group(4))
        if not side or other == frozenset() or duration <= 0:
            raise ValueError(f"{text!r}: a partition needs hosts and a duration > 0")
        if other is not None and side & other:
            raise ValueError(f"{text!r}: a host on both sides")
        return cls(side, start, duration, other)


def robot_host(rid: int) -> str:
    return f"r{rid}"


@dataclass(frozen=True)
class Plan:
    """The hosts of one run and everything that makes them."""

    run_id: str
    hosts: tuple[str, ...]  # world first, then the robots
    default: Impairment = Impairment()
    links: dict[frozenset[str], Impairment] = field(default_factory=dict)
    partitions: tuple[Partition, ...] = ()

    def namespace(self, host: str) -> str:
        return netns_name(self.run_id, host)

    @property
    def hub(self) -> str:
        return self.namespace(HUB)

    @property
    def namespaces(self) -> list[str]:
        return [self.hub, *(self.namespace(h) for h in self.hosts)]

    def address(self, host: str) -> str:
        return host_address(host)

    def impairment(self, a: str, b: str) -> Impairment:
        return self.links.get(frozenset((a, b)), self.default)

    def pairs(self) -> list[tuple[str, str]]:
        return [(a, b) for i, a in enumerate(self.hosts) for b in self.hosts[i + 1:]]

    def endpoint(self, host: str) -> str:
        """Where ``host``'s Zenoh listens (mutual TLS over TCP)."""
        return f"tls/{self.address(host)}:{ZENOH_PORT}"

    def wrap(self, host: str, cmd: Sequence[str]) -> list[str]:
        """``cmd`` run inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.namespace(host), *cmd]

    def relay_links(self) -> dict[str, dict[str, float]]:
        """The relay's table: ``"<addr>-<addr>"`` (either order) -> delay, jitter (ms)."""
        out = {}
        for a, b in self.pairs():
            imp = self.impairment(a, b)
            if imp.delay_ms > 0:
                for x, y in ((a, b), (b, a)):
                    out[f"{self.address(x)}-{self.address(y)}"] = {
                        "delay_ms": imp.delay_ms, "jitter_ms": imp.jitter_ms}
        return out


def netns_name(run_id: str, host: str) -> str:
    return f"{PREFIX}{run_id}-{host}"


def host_address(host: str) -> str:
    hosts = list(SUBNET.hosts())
    if host == HUB:
        return str(hosts[0])
    if host == WORLD:
        return str(hosts[1])
    rid = int(host[1:])
    if not 0 <= rid < MAX_ROBOTS:
        raise ValueError(f"at most {MAX_ROBOTS} robots on a run's hosts")
    return str(hosts[9 + rid])


def make_plan(run_id: str, robots: int, *, default: Impairment = Impairment(),
              links: dict[frozenset[str], Impairment] | None = None,
              partitions: Iterable[Partition] = ()) -> Plan:
    """The plan of a run of ``robots`` robots (raises ValueError for a name it does not know)."""
    if not re.fullmatch(r"[A-Za-z0-9_]+(-[A-Za-z0-9_]+)*", run_id):
        raise ValueError(f"run id {run_id!r}: letters, digits, _ and - only")
    if robots > MAX_ROBOTS:
        raise ValueError(f"at most {MAX_ROBOTS} robots on a run's hosts, not {robots}")
    hosts = (WORLD, *(robot_host(r) for r in range(robots)))
    parts = tuple(partitions)
    for p in parts:
        unknown = sorted((p.side | (p.other or frozenset())) - set(hosts))
        if unknown:
            raise ValueError(f"partition names hosts the run does not have: {unknown}")
    for pair in links or {}:
        if not pair <= set(hosts) or len(pair) != 2:
            raise ValueError(f"link {sorted(pair)}: not a pair of the run's hosts")
    return Plan(run_id, hosts, default, dict(links or {}), parts)


# ------------------------------------------------------------------------------ commands


def setup_commands(plan: Plan) -> list[list[str]]:
    """The commands that make the hub, the hosts, their links, the redirect and the loss."""
    hub = plan.hub
    hub_addr = plan.address(HUB)
    cmds = [["ip", "netns", "add", ns] for ns in plan.namespaces]
    cmds += [["ip", "-n", hub, "link", "set", "lo", "up"],
             ["ip", "-n", hub, "link", "add", BRIDGE, "type", "bridge"],
             ["ip", "-n", hub, "addr", "add", f"{hub_addr}/{SUBNET.prefixlen}", "dev", BRIDGE],
             ["ip", "-n", hub, "link", "set", BRIDGE, "up"]]
    for h in plan.hosts:
        ns = plan.namespace(h)
        cmds += [["ip", "link", "add", f"h-{h}", "netns", hub, "type", "veth", "peer", "name",
                  "eth0", "netns", ns],
                 ["ip", "-n", hub, "link", "set", f"h-{h}", "master", BRIDGE, "up"],
                 ["ip", "-n", ns, "link", "set", "lo", "up"],
                 ["ip", "-n", ns, "addr", "add", f"{plan.address(h)}/32", "dev", "eth0"],
                 ["ip", "-n", ns, "link", "set", "eth0", "up"],
                 ["ip", "-n", ns, "route", "add", f"{hub_addr}/32", "dev", "eth0"],
                 ["ip", "-n", ns, "route", "add", str(SUBNET), "via", hub_addr, "dev", "eth0"]]
    for ns in plan.namespaces:
        cmds += [_ipt(ns, "-N", CHAIN), _ipt(ns, "-N", COUNT),
                 _ipt(ns, "-A", "INPUT", "-j", CHAIN)]
    cmds.append(_ipt(hub, "-t", "nat", "-A", "PREROUTING", "-i", BRIDGE, "-p", "tcp",
                     "-j", "REDIRECT", "--to-ports", str(RELAY_PORT)))
    for a, b in plan.pairs():
        loss = plan.impairment(a, b).loss
        if loss > 0:
            for ns, rule in _pair_matches(plan, a, b):
                cmds += [_ipt(ns, "-A", *rule, "-j", COUNT),
                         _ipt(ns, "-A", *rule, "-m", "statistic", "--mode", "random",
                              "--probability", f"{loss:.6g}", "-j", "DROP")]
    return cmds


def partition_commands(plan: Plan, part: Partition, *, on: bool) -> list[list[str]]:
    """The DROP rules that cut ``part.side`` from the rest (``on``) or take them out again.
    Inserted at the top of the run's chain: they drop before the loss rules count."""
    cmds = []
    for a, b in part.cut(plan.hosts):
        for ns, (chain, *match) in _pair_matches(plan, a, b):
            where = ["-I", chain, "1"] if on else ["-D", chain]
            cmds.append(_ipt(ns, *where, *match, "-j", "DROP"))
    return cmds


def _pair_matches(plan: Plan, a: str, b: str) -> list[tuple[str, list[str]]]:
    """``(namespace, [CHAIN, match...])`` of the first leg of every connection between ``a``
    and ``b``, each direction of it: in the hub, from the connecting host to the peer it meant;
    in the connecting host, from the peer (the relay's answers, un-NATed)."""
    out = []
    for x, y in ((a, b), (b, a)):  # x connects to y
        ax, ay = plan.address(x), plan.address(y)
        out.append((plan.hub, [CHAIN, "-s", ax, "-m", "conntrack", "--ctorigdst", ay]))
        out.append((plan.namespace(x), [CHAIN, "-s", ay]))
    return out


def _ipt(ns: str, *args: str) -> list[str]:
    return ["ip", "netns", "exec", ns, IPT, "-w", *args]


def teardown_commands(namespaces: Iterable[str]) -> list[list[str]]:
    """Delete the namespaces (their links go with them; the hub last)."""
    names = sorted(namespaces, key=lambda n: n.endswith(f"-{HUB}"))
    return [["ip", "netns", "del", ns] for ns in names]


def runs_of(netns_list: Iterable[str]) -> dict[str, list[str]]:
    """``ip netns list``'s names of ringfence runs, by run id (names of others are left)."""
    out: dict[str, list[str]] = {}
    for line in netns_list:
        name = line.split()[0] if line.split() else ""
        m = re.fullmatch(re.escape(PREFIX) + r"(.+)-(hub|world|r\d+)", name)
        if m:
            out.setdefault(m.group(1), []).append(name)
    return out


def active_partitions(plan: Plan, t: float) -> set[int]:
    """Indices of the partitions in force at mission time ``t``."""
    return {i for i, p in enumerate(plan.partitions) if p.start <= t < p.end}


def parse_link(text: str) -> tuple[frozenset[str], Impairment]:
    """``A-B=DELAY/JITTER/LOSS`` (hosts ``world`` or robot ids; ms, ms, fraction):
    ``world-2=50/20/0.05``."""
    m = re.fullmatch(r"(\w+)-(\w+)=([0-9.]+)/([0-9.]+)/([0-9.]+)", text.strip())
    if not m:
        raise ValueError(f"{text!r}: expected A-B=DELAY/JITTER/LOSS, e.g. world-2=50/20/0.05")
    a, b = (h if h == WORLD else robot_host(int(h)) for h in m.group(1, 2))
    if a == b:
        raise ValueError(f"{text!r}: a link joins two hosts")
    return frozenset((a, b)), Impairment(float(m.group(3)), float(m.group(4)), float(m.group(5)))


def netns_endpoints(plan: Plan, topology: str, roster: Sequence[int]
                    ) -> tuple[Endpoints, dict[int, Endpoints]]:
    """The Zenoh endpoints of the world and the robots on their own hosts: ``ring`` links as
    on one host (:func:`runtime.session.ring_endpoints`), each host on its own address;
    ``mesh``: the robots connect to the world and gossip links the rest (over the relay too:
    the processes connect to each other's real addresses)."""
    if topology == "ring":
        return ring_endpoints(plan.endpoint, roster)
    world = Endpoints(listen=[plan.endpoint(WORLD)], connect=[])
    return world, {r: Endpoints(listen=[plan.endpoint(robot_host(r))],
                                connect=[plan.endpoint(WORLD)]) for r in roster}


def counters_commands(plan: Plan) -> dict[str, list[str]]:
    """Per namespace, the command that lists its INPUT and the run's chain with counters."""
    return {ns: _ipt(ns, "-L", "-v", "-n", "-x") for ns in plan.namespaces}


def parse_counters(text: str) -> dict[str, int]:
    """From ``iptables -L -v -n -x``: ``packets`` that entered the run's chain (every TCP
    packet at this end), ``lossy`` of them drawn by a loss rule, ``dropped`` by its DROP rules
    (loss and cuts)."""
    out = {"packets": 0, "lossy": 0, "dropped": 0}
    chain = None
    for line in text.splitlines():
        words = line.split()
        if words[:1] == ["Chain"]:
            chain = words[1] if len(words) > 1 else None
            continue
        if len(words) < 3 or not words[0].isdigit():
            continue
        if chain == "INPUT" and words[2] == CHAIN:
            out["packets"] += int(words[0])
        elif chain == CHAIN and words[2] == "DROP":
            out["dropped"] += int(words[0])
        elif chain == CHAIN and words[2] == COUNT:
            out["lossy"] += int(words[0])
    return out
