"""The options of a run, declared once.

:class:`RunOptions` is every option of ``ringfence run``: its fields (type, constraint, help,
default) are the command line's flags (:mod:`runtime.flags`). The settings of a child process,
:class:`AgentSettings` and :class:`WorldSettings`, are built from the same declarations: the
run options a process takes (``AGENT_TAKES``, ``WORLD_TAKES``) plus what the launcher decides
per process (:class:`ProcessSettings`: run id, endpoints, output directory, ...). The launcher
hands them down in the run manifest (:mod:`runtime.manifest`); ``python -m agent`` and
``python -m world`` also take each as a flag of its own (the container setup uses those).

Checks that need the scenario (a ``--kill`` of a robot the team does not have) are in
:func:`check_team`.
"""

from __future__ import annotations

import typing
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta, Struct

from runtime.faults import FaultSpec
from runtime.flags import FINITE, OptionError, flag_name

Clock = Literal["lockstep", "realtime"]


class RunOptions(Struct, forbid_unknown_fields=True):
    """Every option of one ``ringfence run`` (a field per flag)."""

    config: Annotated[str, Meta(description="the scenario (TOML)")]
    robots: Annotated[int, Meta(ge=3, description="team size (overrides the config)")
                      ] | None = None
    seed: Annotated[int, Meta(ge=0, description="mission seed (default the config's)")
                    ] | None = None
    clock: Annotated[Clock, Meta(
        description="lockstep: a tick when every robot answered (repeatable, fast); realtime: a "
                    "tick every dt of wall time")] = "lockstep"
    headless: Annotated[bool, Meta(description="no live view, plain log lines")] = False
    quiet: Annotated[bool, Meta(extra={"cli": False})] = False  # no view, no last line (bench)
    kill: Annotated[list[str], Meta(
        description="SIGKILL robot ID at mission time T (repeatable); ID 'holder': the token "
                    "holder at T", extra={"metavar": "ID@T"})] = []
    freeze: Annotated[list[str], Meta(
        description="SIGSTOP robot ID at mission time T (detected by the Zenoh lease)",
        extra={"metavar": "ID@T"})] = []
    kill_on_win: Annotated[list[Annotated[int, Meta(ge=0)]], Meta(
        description="robot ID SIGKILLs itself when it is first announced a round's winner, "
                    "before it commits (repeatable)", extra={"metavar": "ID"})] = []
    summary_json: Annotated[str, Meta(description="also write the summary here")] | None = None
    metrics: Annotated[str, Meta(description="per robot per tick CSV")] | None = None
    time_limit: Annotated[float, Meta(gt=0, le=FINITE, description="mission time limit (s)")
                          ] | None = None
    wall_limit: Annotated[float, Meta(
        gt=0, le=FINITE, description="wall-clock limit (s); default 120 + 3 x the mission time "
                                  "limit (+ robots x it in lockstep with [planner] budget = "
                                  "cpu)")] | None = None
    settle: Annotated[float, Meta(ge=0, le=FINITE, description="keep running after the goal (s)")
                      ] = 0.0
    zenoh_config: Annotated[str, Meta(description="JSON5 Zenoh config for every process")
                            ] | None = None
    connect: Annotated[list[str], Meta(
        description="extra Zenoh endpoint every process connects to (repeatable)",
        extra={"metavar": "EP"})] = []
    listen: Annotated[list[str], Meta(
        description="endpoint the world listens on (default tcp/127.0.0.1:<free port>)",
        extra={"metavar": "EP"})] = []
    multicast: Annotated[bool, Meta(description="multicast scouting on")] = False
    agent_nice: Annotated[int, Meta(
        ge=0, le=19, description="robots run N nice levels below the world (default: the least "
        "N with 1.25^N >= robots, so the team weighs no more than the world; 0: equal)",
        extra={"metavar": "N"})] | None = None
    topology: Annotated[Literal["ring", "mesh"], Meta(
        description="ring: Zenoh routers, each robot linked to the world and its next robots "
                    "over Unix sockets (default); mesh: peers over TCP, gossip links all (the "
                    "default with --connect/--listen/--multicast/--zenoh-config)")] | None = None
    hosts: Annotated[Literal["local", "netns"], Meta(
        description="local: every process on this host's loopback; netns: each in a network "
                    "namespace of its own, linked through a bridge, with the --link-* "
                    "impairments (needs root; docs/running.md)")] = "local"
    link_delay_ms: Annotated[float, Meta(
        ge=0, le=10_000, description="netns: one-way delay of every link (ms)")] = 0.0
    link_jitter_ms: Annotated[float, Meta(
        ge=0, le=10_000, description="netns: the delay varies uniformly by up to this (ms)")
                              ] = 0.0
    link_loss: Annotated[float, Meta(
        ge=0, lt=1, description="netns: fraction of packets lost each way on every link",
        extra={"metavar": "P"})] = 0.0
    link: Annotated[list[str], Meta(
        description="netns: one link's own impairment, A-B=DELAY/JITTER/LOSS (hosts world or "
                    "robot ids; repeatable)", extra={"metavar": "SPEC"})] = []
    partition: Annotated[list[str], Meta(
        description="netns: cut robots from the other robots at mission time T for D s, "
                    "HOSTS@T+D (3,4@10+5), or hosts from hosts, HOSTS-HOSTS@T+D (world-2@12+2: "
                    "the world from robot 2); repeatable", extra={"metavar": "SPEC"})] = []
    lease_ms: Annotated[int, Meta(
        ge=1, description="Zenoh lease of every process (ms): a frozen one is "
                                         "noticed after about this long")] = 1000
    tick_deadline: Annotated[float, Meta(
        ge=0.01, le=FINITE, description="lockstep failsafe: longest wait of the world for a "
                                        "tick's answers and gates (wall s, at least 0.01; each "
                                        "firing is counted)")] = 10.0
    state_wait: Annotated[float, Meta(
        gt=0, le=FINITE, description="lockstep failsafe: longest wait of a robot for its "
                                     "neighbours' states of a tick (wall s)")] = 2.0
    bundle_wait: Annotated[float, Meta(
        gt=0, le=FINITE, description="lockstep failsafe: longest wait of a robot for the bids "
                                     "behind it (wall s)")] = 2.0
    bid_wait: Annotated[float, Meta(
        gt=0, le=FINITE, description="lockstep failsafe: longest wait of the token holder for "
                                     "a round's bids (wall s)")] = 4.0
    winner_wait: Annotated[float, Meta(
        gt=0, le=FINITE, description="lockstep failsafe: longest wait of the token holder for "
                                     "the winner's plan (wall s)")] = 4.0
    drop_rate: Annotated[float, Meta(
        ge=0, lt=1, description="drop a fraction P of relay messages at the sender (tests the "
                                "anti-entropy path)", extra={"metavar": "P"})] = 0.0
    run_dir: Annotated[str, Meta(description="default runs/<run-id>")] | None = None
    run_id: Annotated[str, Meta(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$", extra={
                                "expect": "1 to 64 letters, digits, _ or -"},
                                description="default a fresh uuid")] | None = None
    viewer: Annotated[Literal["auto", "spawn", "connect", "web", "none"], Meta(
        description="Rerun: auto = a native viewer if there is a display, else save the "
                    "recording; spawn = native viewer; connect = stream to --viewer-url; web = "
                    "serve the web viewer on 127.0.0.1; none = no Rerun (unless --rrd)")] = "auto"
    viewer_url: Annotated[str, Meta(
        description="connect: the viewer's proxy (default rerun+http://127.0.0.1:9876/proxy)",
        extra={"metavar": "URL"})] | None = None
    rrd: Annotated[str, Meta(
        description="where to save the recording (default <run dir>/recording.rrd)",
        extra={"metavar": "PATH"})] | None = None
    tls_ca_cert: Annotated[str, Meta(
        description="sign the run's certificates with this CA (PEM; with --tls-ca-key) "
                    "instead of a fresh one: processes started elsewhere with certificates of "
                    "the same CA join the run (docs/security.md)", extra={"metavar": "PEM"})
                           ] | None = None
    tls_ca_key: Annotated[str, Meta(description="the private key of --tls-ca-cert (PEM)",
                                    extra={"metavar": "PEM"})] | None = None
    plain: Annotated[bool, Meta(extra={"cli": False})] = False  # bench only: no TLS, no ACL
    unsigned: Annotated[bool, Meta(extra={"cli": False})] = False  # bench only: no signatures

    def faults(self) -> list[FaultSpec]:
        """``--kill`` and ``--freeze`` as fault specs (raises :class:`OptionError`)."""
        return parse_faults(self.kill, self.freeze)


def parse_faults(kill: list[str], freeze: list[str]) -> list[FaultSpec]:
    out = []
    for kind, texts in (("kill", kill), ("freeze", freeze)):
        for text in texts:
            try:
                out.append(FaultSpec.parse(text, kind))
            except ValueError as e:
                raise OptionError(flag_name(kind), str(e)) from None
    return out


def validated(opts: RunOptions) -> RunOptions:
    """``opts`` checked against its declaration (a struct built in code is not checked when it
    is made); raises :class:`OptionError` naming the flag."""
    from runtime.flags import convert

    out = convert(RunOptions, msgspec.structs.asdict(opts), positional=("config",))
    out.faults()
    if (out.tls_ca_cert is None) != (out.tls_ca_key is None):
        given = "--tls-ca-cert" if out.tls_ca_key is None else "--tls-ca-key"
        raise OptionError(given, "--tls-ca-cert and --tls-ca-key go together")
    if out.plain and out.tls_ca_cert:
        raise OptionError("--tls-ca-cert", "a plain run has no certificates")
    return out


def check_kills(faults: list[FaultSpec], robots: int) -> None:
    """The faults name robots of a team of ``robots`` (or the holder)."""
    for f in faults:
        if f.robot >= robots:
            raise OptionError(flag_name(f.kind), f"robot {f.robot} is not in a team of "
                              f"{robots} (ids 0..{robots - 1})")


def check_team(opts: RunOptions, robots: int) -> None:
    """The options that name robots name robots of a team of ``robots``."""
    check_kills(opts.faults(), robots)
    for rid in opts.kill_on_win:
        if rid >= robots:
            raise OptionError("--kill-on-win", f"robot {rid} is not in a team of {robots} "
                              f"(ids 0..{robots - 1})")


# ------------------------------------------------------------------------ child processes


class ProcessSettings(Struct, kw_only=True):
    """What the launcher decides for each process of a run (not options of the run)."""

    run_id: Annotated[str, Meta(min_length=1, description="the run's id (keys, liveliness)")]
    out: Annotated[str, Meta(description="directory for this process's outputs")] = "."
    listen: Annotated[list[str], Meta(description="Zenoh endpoint to listen on (repeatable)",
                                      extra={"metavar": "EP"})] = []
    connect: Annotated[list[str], Meta(description="Zenoh endpoint to connect to (repeatable)",
                                       extra={"metavar": "EP"})] = []
    zenoh_mode: Annotated[Literal["peer", "router"], Meta(
        description="router: link only to --connect (the launcher's ring topology)")] = "peer"
    parent_pid: Annotated[int, Meta(ge=1, description="exit when this process is gone")
                          ] | None = None
    rrd: Annotated[str, Meta(description="save this process's Rerun recording here",
                             extra={"metavar": "PATH"})] | None = None
    rerun_url: Annotated[str, Meta(description="stream to a Rerun viewer at this proxy URL",
                                   extra={"metavar": "URL"})] | None = None
    tls_ca: Annotated[str, Meta(description="the run's CA certificate (PEM): mutual TLS on "
                                "every link, access control on (with --tls-cert, --tls-key)",
                                extra={"metavar": "PEM"})] | None = None
    tls_cert: Annotated[str, Meta(description="this process's certificate (PEM; common name "
                                  "world or robot<id>)", extra={"metavar": "PEM"})] | None = None
    tls_key: Annotated[str, Meta(description="this process's private key (PEM)",
                                 extra={"metavar": "PEM"})] | None = None
    sign_key: Annotated[str, Meta(
        description="this process's Ed25519 key (PEM): a robot signs every relay it originates "
                    "(with --signers; required with the TLS files), the world attests every "
                    "obstacle it shows a robot", extra={"metavar": "PEM"})] | None = None


class _AgentOwn(Struct, kw_only=True):
    id: Annotated[int, Meta(ge=0, description="this robot's id")]
    switch_lead: Annotated[float, Meta(
        ge=0, le=FINITE, description="extra time (s) added to the measured lead of a plan switch")
                           ] = 0.0
    missing_grace: Annotated[float, Meta(
        gt=0, le=FINITE, description="drop a neighbour whose token never appeared after this "
                                  "long (s)")] = 10.0
    die_on_win: Annotated[bool, Meta(
        description="fault injection: SIGKILL myself when I am announced a round's winner")
                          ] = False
    nice: Annotated[int, Meta(ge=0, le=19, description="lower this process's CPU priority by N "
                              "(ringfence run: --agent-nice)", extra={"metavar": "N"})] = 0
    signers: Annotated[str, Meta(
        description="every robot's public key (JSON, signers.json beside ca.pem): a relay "
                    "whose origin's signature does not check is dropped, never forwarded",
        extra={"metavar": "JSON"})] | None = None


class _WorldOwn(Struct, kw_only=True):
    no_config_faults: Annotated[bool, Meta(description="ignore the scenario's [[faults]]")
                                ] = False
    pids_file: Annotated[str, Meta(description="the launcher's {\"robots\": {id: pid}}")
                         ] | None = None
    startup_timeout: Annotated[float, Meta(
        gt=0, le=FINITE, description="wall s to wait for every robot's hello")] = 60.0
    plan_timeout: Annotated[float, Meta(
        gt=0, le=FINITE, description="wall s to wait for the first plan (or the hold of a "
        "team still searching), from the holder's last planning progress")] = 600.0


#: The run options each process takes, as they are (the rest is the launcher's own).
SHARED = ("config", "robots", "seed", "clock", "lease_ms", "zenoh_config", "multicast")
WAITS = ("state_wait", "bundle_wait", "bid_wait", "winner_wait")  # a robot's failsafes
AGENT_TAKES = (*SHARED, *WAITS, "drop_rate", "unsigned")
WORLD_TAKES = (*SHARED, "kill", "freeze", "settle", "time_limit", "tick_deadline")


def _combine(name: str, *parts: tuple[type[Struct], tuple[str, ...] | None]) -> Any:
    """A struct of the named fields of ``parts`` (None: all), with their declarations."""
    fields: list[tuple[Any, ...]] = []
    for struct, names in parts:
        hints = typing.get_type_hints(struct, include_extras=True)
        for f in msgspec.structs.fields(struct):
            if names is not None and f.name not in names:
                continue
            if f.default_factory is not msgspec.NODEFAULT:
                fields.append((f.name, hints[f.name],
                               msgspec.field(default_factory=f.default_factory)))
            elif f.default is not msgspec.NODEFAULT:
                fields.append((f.name, hints[f.name], f.default))
            else:
                fields.append((f.name, hints[f.name]))
    assert len({f[0] for f in fields}) == len(fields), name
    return msgspec.defstruct(name, fields, kw_only=True, forbid_unknown_fields=True,
                             module=__name__)


#: One robot process: :class:`ProcessSettings`, ``AGENT_TAKES`` and the robot's own.
AgentSettings = _combine("AgentSettings", (RunOptions, AGENT_TAKES), (ProcessSettings, None),
                         (_AgentOwn, None))
#: The world process: :class:`ProcessSettings`, ``WORLD_TAKES`` and the world's own.
WorldSettings = _combine("WorldSettings", (RunOptions, WORLD_TAKES), (ProcessSettings, None),
                         (_WorldOwn, None))


class _SimOwn(Struct, kw_only=True):
    no_noise: Annotated[bool, Meta(description="perfect localization")] = False
    quiet: Annotated[bool, Meta(description="no progress bars")] = False
    planner: Annotated[Literal["single", "team"], Meta(
        description="team: the robots' own decision cores over an in-process ring, as a "
                    "lockstep run (the same plans); single: one tree plans for the team, "
                    "knowing every obstacle (a fast baseline)")] = "team"
    iterations: Annotated[int, Meta(
        gt=0, description="single: iterations per round (default "
                          "planner.iterations_per_round)")] | None = None
    run_dir: Annotated[str, Meta(
        description="also write summary.json, metrics.csv and plans.json here (for `ringfence "
                    "report`)")] | None = None


#: ``ringfence sim``: the run options that mean the same in process, and the sim's own.
SimOptions = _combine("SimOptions",
                      (RunOptions, ("config", "seed", "summary_json", "metrics", "settle",
                                    "kill", "drop_rate")),
                      (_SimOwn, None))
