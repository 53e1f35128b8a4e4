"""Zenoh session configuration shared by the world and the robot processes.

Two topologies (``ringfence run --topology``):

- ``mesh``: peer mode; multicast scouting off unless asked for, peers find each other through
  explicit ``connect`` endpoints plus gossip, and every process links to every other (a full
  mesh: ``N (N + 1) / 2`` links, each with its keep-alives). Works everywhere, across hosts and
  container networks too.
- ``ring``: every process is a Zenoh router with a few links that do not grow with ``N``: robot
  ``i`` links to the world and to the robots ``i+1 … i+CHORDS`` of the roster (so to ``i-1 …
  i-CHORDS`` through their links), over TLS on loopback (or, without credentials, Unix sockets
  in a run's own directory); the routers' link-state routing carries anything else (a
  neighbour across a gap of dead robots is reached over the chords or the world). No gossip,
  no multicast. One host only.

With an :class:`~runtime.credentials.Identity` every link is mutual TLS against the run's CA
(Zenoh's TLS does not run over Unix sockets, and its user/password authentication proves only
the connecting side to the listening one, so the ring uses TLS on loopback too), and with
``acl`` (:func:`runtime.acl.access_control`) each process enforces who may say and hear what.
"""

from __future__ import annotations

import gc
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import zenoh

    from runtime.credentials import Identity


def zenoh_config(
    *,
    listen: Sequence[str],
    connect: Sequence[str],
    multicast: bool = False,
    lease_ms: int = 1000,
    keep_alive: int = 4,
    gossip: bool = True,
    config_file: str | None = None,
    mode: str = "peer",
    identity: Identity | None = None,
    acl: dict[str, Any] | None = None,
) -> zenoh.Config:
    """A Zenoh config (peer mode unless ``mode="router"``). Explicit arguments override what
    ``config_file`` says.

    ``lease_ms`` is the lease *this* process announces: a frozen process is noticed by the
    others after its own lease, so 1000 ms gives a SIGSTOP detection within ~1 s.
    ``keep_alive`` is the number of keep-alives sent per lease. With ``multicast=False``,
    peers find each other through ``connect`` endpoints plus gossip (full mesh).
    ``mode="router"`` (the ``ring`` topology) links only to ``connect`` and whoever connects
    here: no gossip or multicast auto-connection; endpoints not up yet are retried quickly.
    Zenoh's shared memory is off, whatever ``config_file`` says (see the comment below).
    ``identity``: this process's TLS files (mutual TLS on every ``tls/`` link); ``acl``: the
    run's access control (both replace what ``config_file`` says of them).
    """
    if lease_ms <= 0 or keep_alive <= 0:
        raise ValueError("lease_ms and keep_alive must be positive")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    import zenoh  # (here: the launcher's command line reads TOPOLOGIES without loading Zenoh)

    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if mode == "router":
        multicast = False
        conf.insert_json5("scouting/gossip/autoconnect", '{router: [], peer: []}')
        conf.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    conf.insert_json5("scouting/gossip/enabled", json.dumps(bool(gossip)))
    conf.insert_json5("transport/link/tx/lease", str(int(lease_ms)))
    conf.insert_json5("transport/link/tx/keep_alive", str(int(keep_alive)))
    # Zenoh's shared memory makes its pool lazily, at the first large put (a plan): a CPU spike
    # mid-mission in every robot in turn, for messages of a few KB (docs/measured.md).
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if identity is not None:
        conf.insert_json5("transport/link/tls", json.dumps(tls_section(identity)))
    if acl is not None:
        conf.insert_json5("access_control", json.dumps(acl))
    return conf


def tls_section(identity: Identity) -> dict[str, Any]:
    """Zenoh's ``transport/link/tls`` for ``identity``: the same certificate to listen and to
    connect, the peer's certificate required both ways (mTLS). The peer's host name is not
    checked against its certificate: a peer is known by its certificate's common name, which
    the access control checks (gossip and containers give addresses no certificate names)."""
    return {"root_ca_certificate": identity.ca, "enable_mtls": True,
            "listen_certificate": identity.cert, "listen_private_key": identity.key,
            "connect_certificate": identity.cert, "connect_private_key": identity.key,
            "verify_name_on_connect": False}


MODES = ("peer", "router")
TOPOLOGIES = ("ring", "mesh")
CHORDS = 2  # ring: links to the next CHORDS robots of the roster (any CHORDS adjacent deaths
#             still leave a robot linked to a live one of each side; the world links to all)
CONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 2}
SOCKET_PATH_MAX = 100  # bytes; AF_UNIX allows 107 on Linux


@dataclass(frozen=True)
class Endpoints:
    """One process's Zenoh endpoints."""

    listen: list[str]
    connect: list[str]


def ring_endpoints(where: str | Callable[[str], str], roster: Sequence[int],
                   chords: int = CHORDS) -> tuple[Endpoints, dict[int, Endpoints]]:
    """The ``ring`` topology: ``(world, {robot id: endpoints})`` over Unix sockets in the
    directory ``where``, or on the endpoint ``where(name)`` of each process (``world``,
    ``r<id>``; e.g. ``tls/127.0.0.1:<port>``). Robot ``roster[j]`` connects to the world and
    to ``roster[j+1 … j+chords]`` (cyclically; a link is opened by one side only), so a robot
    has at most ``2·chords + 1`` links whatever the team size."""
    if chords < 1:
        raise ValueError(f"chords must be >= 1, got {chords}")
    made: dict[str, str] = {}

    def ep(name: str) -> str:
        if name not in made:
            made[name] = where(name) if callable(where) else _unix_endpoint(where, name)
        return made[name]

    world = Endpoints(listen=[ep("world")], connect=[])
    n = len(roster)
    opened: set[frozenset[int]] = set()
    robots = {}
    for j, rid in enumerate(roster):
        ahead = []
        for d in range(1, chords + 1):
            pair = frozenset((j, (j + d) % n))
            if len(pair) == 2 and pair not in opened:  # each link opened by one side only
                opened.add(pair)
                ahead.append(roster[(j + d) % n])
        robots[rid] = Endpoints(listen=[ep(f"r{rid}")],
                                connect=[world.listen[0], *(ep(f"r{r}") for r in ahead)])
    return world, robots


def _unix_endpoint(sock_dir: str, name: str) -> str:
    path = f"{sock_dir.rstrip('/')}/{name}.sock"
    if len(path.encode()) > SOCKET_PATH_MAX:
        raise ValueError(f"Unix socket path too long ({len(path.encode())} bytes > "
                         f"{SOCKET_PATH_MAX}): {path}")
    return f"unixsock-stream/{path}"


def quiet_gc() -> None:
    """Make Python's cyclic GC rare in a long-running process: the start-up objects are frozen
    out of it and collections of the young generation happen 100x less often (a tick allocates
    many short-lived, acyclic objects)."""
    gc.collect()
    gc.freeze()
    gc.set_threshold(70_000, 20, 100)


def security(st: Any, robots: int) -> dict[str, Any]:
    """``zenoh_config``'s ``identity`` and ``acl`` for a process's settings (``tls_ca``,
    ``tls_cert``, ``tls_key``, ``run_id``, ``zenoh_mode``): nothing without TLS files; raises
    :class:`~runtime.flags.OptionError` when only some are given."""
    from runtime.flags import OptionError

    files = {"--tls-ca": st.tls_ca, "--tls-cert": st.tls_cert, "--tls-key": st.tls_key}
    if not any(files.values()):
        return {}
    missing = [flag for flag, v in files.items() if not v]
    if missing:
        raise OptionError(missing[0], "the TLS files go together: --tls-ca, --tls-cert, "
                          "--tls-key")
    check_tls_endpoints(st.listen, st.connect)
    from runtime.acl import access_control
    from runtime.credentials import Identity, bound_run

    bound = bound_run(st.tls_cert)  # (my certificate says whether the run's are bound)
    if bound is not None and bound != st.run_id:
        raise OptionError("--tls-cert", f"a certificate of run {bound!r}, not of {st.run_id!r}")
    return {"identity": Identity(ca=st.tls_ca, cert=st.tls_cert, key=st.tls_key),
            "acl": access_control(st.run_id, robots, relay_world=st.zenoh_mode == "router",
                                  bound=bound is not None)}


def check_tls_endpoints(listen: Sequence[str], connect: Sequence[str]) -> None:
    """With credentials every link is TLS: raises :class:`~runtime.flags.OptionError` for a
    ``--listen`` or ``--connect`` endpoint that is not ``tls/`` (a plain ``tcp/`` listener
    would take sessions that prove nothing)."""
    from runtime.flags import OptionError

    for flag, eps in (("--listen", listen), ("--connect", connect)):
        for ep in eps:
            if not ep.startswith("tls/"):
                raise OptionError(flag, f"{ep!r}: every link of a run is mutual TLS, give a "
                                  "tls/HOST:PORT endpoint")
