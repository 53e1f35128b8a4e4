"""``ringfence run --hosts netns``: the shell that makes the hosts of a run and unmakes them.

The plan (names, addresses, commands, rules) is :mod:`runtime.netns`; this module runs it:
it takes the run's lock (``/run/ringfence/netns/<run id>.lock``, ``flock``: a SIGKILLed
launcher frees it), removes what earlier runs left whose lock nobody holds (their processes,
then their namespaces, by the run id in the names), makes the namespaces, links and rules,
starts the delaying relay (:mod:`ringfence.relay`) in the hub, applies the partition schedule
at the mission times the world reports, and at the end ends every process left in the run's
namespaces and deletes them (their links go with them). Needs root: without it, a clear
:class:`~runtime.flags.OptionError` (exit 2) before anything is made.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

from ringfence.procs import ProcessGroup
from runtime import netns
from runtime.files import write_json
from runtime.flags import OptionError
from runtime.netns import Impairment, Partition, Plan
from runtime.pids import pid_alive

log = logging.getLogger("ringfence")
NEEDS = ("ip", "iptables")


def hosts_for(opts: Any, run_id: str, robots: int) -> Hosts | None:
    """The hosts of a run (None: every process on this host's loopback); raises
    :class:`OptionError` for options that do not go together or a machine that cannot."""
    impair = {"--link-delay-ms": opts.link_delay_ms, "--link-jitter-ms": opts.link_jitter_ms,
              "--link-loss": opts.link_loss, "--link": opts.link, "--partition": opts.partition}
    if opts.hosts != "netns":
        given = [flag for flag, v in impair.items() if v]
        if given:
            raise OptionError(given[0], "link impairments need --hosts netns")
        return None
    if opts.plain:
        raise OptionError("--hosts", "a run on hosts of their own speaks mutual TLS")
    for flag, v in (("--listen", opts.listen), ("--connect", opts.connect),
                    ("--multicast", opts.multicast), ("--zenoh-config", opts.zenoh_config)):
        if v:
            raise OptionError(flag, "--hosts netns gives every process its own address")
    try:
        default = Impairment(opts.link_delay_ms, opts.link_jitter_ms, opts.link_loss)
    except ValueError as e:
        raise OptionError("--link-jitter-ms", str(e)) from None
    links, parts = {}, []
    for text in opts.link:
        try:
            pair, imp = netns.parse_link(text)
        except ValueError as e:
            raise OptionError("--link", str(e)) from None
        links[pair] = imp
    for text in opts.partition:
        try:
            parts.append(Partition.parse(text))
        except ValueError as e:
            raise OptionError("--partition", str(e)) from None
    try:
        plan = netns.make_plan(run_id, robots, default=default, links=links, partitions=parts)
    except ValueError as e:
        flag = next((f"--{w}" for w in ("partition", "link") if str(e).startswith(w)),
                    "--hosts")
        raise OptionError(flag, str(e)) from None
    check_machine()
    return Hosts(plan)


def check_machine() -> None:
    """Root and the tools, or an :class:`OptionError` that says so."""
    if os.geteuid() != 0:
        raise OptionError("--hosts", "netns makes network namespaces, veth links and iptables "
                          "rules: it needs root (run as root, or without --hosts netns)")
    missing = [t for t in NEEDS if shutil.which(t) is None]
    if missing:
        raise OptionError("--hosts", f"netns needs {', '.join(missing)} (Debian: iproute2, "
                          "iptables)")


def _run(cmd: list[str], check: bool = True) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    if check and out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {out.stderr.strip() or out.returncode}")
    return out


def list_netns() -> list[str]:
    return _run(["ip", "netns", "list"], check=False).stdout.splitlines()


def end_processes_in(namespaces: list[str], grace: float = 2.0) -> None:
    """SIGTERM, then SIGKILL, every process still inside ``namespaces``."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        pids = [int(p) for ns in namespaces
                for p in _run(["ip", "netns", "pids", ns], check=False).stdout.split()]
        if not pids:
            return
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + grace
        while time.monotonic() < deadline and any(pid_alive(p) for p in pids):
            time.sleep(0.05)


def remove_namespaces(namespaces: list[str]) -> None:
    end_processes_in(namespaces)
    for cmd in netns.teardown_commands(namespaces):
        _run(cmd, check=False)


def remove_leftovers(keep: str | None = None) -> list[str]:
    """Delete the namespaces of every run whose lock nobody holds (a launcher that was
    SIGKILLed); returns their run ids."""
    removed = []
    for run_id, names in netns.runs_of(list_netns()).items():
        if run_id == keep:
            continue
        lock = _lock(run_id, wait=False)
        if lock is None:  # its launcher lives
            continue
        remove_namespaces(names)
        _unlock(run_id, lock)
        removed.append(run_id)
    return removed


def _lock(run_id: str, *, wait: bool) -> IO[str] | None:
    Path(netns.LOCK_DIR).mkdir(parents=True, exist_ok=True)
    f = open(Path(netns.LOCK_DIR) / f"{run_id}.lock", "a")  # noqa: SIM115 (held for the run)
    try:
        fcntl.flock(f, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
    except BlockingIOError:
        f.close()
        return None
    return f


def _unlock(run_id: str, f: IO[str]) -> None:
    with contextlib.suppress(OSError):
        (Path(netns.LOCK_DIR) / f"{run_id}.lock").unlink()
    f.close()


class Hosts:
    """The hosts of one run: :meth:`up` before any process starts, :meth:`down` after."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.procs = ProcessGroup()
        self.lock: IO[str] | None = None
        self.made = False
        self.cut: set[int] = set()  # partitions in force
        self.events: list[dict[str, Any]] = []
        self.removed: list[str] = []
        self.stats_path: Path | None = None
        self.counters: dict[str, dict[str, int]] = {}  # per namespace, read before deleting

    def up(self, run_dir: Path) -> None:
        """Make the namespaces, links and rules, start the relay (raises RuntimeError)."""
        self.lock = _lock(self.plan.run_id, wait=True)
        self.removed = remove_leftovers(keep=self.plan.run_id)
        if self.removed:
            log.info("removed the namespaces of earlier runs: %s", ", ".join(self.removed))
        remove_namespaces(netns.runs_of(list_netns()).get(self.plan.run_id, []))
        self.made = True
        for cmd in netns.setup_commands(self.plan):
            _run(cmd)
        links = write_json(run_dir / "links.json", self.plan.relay_links())
        self.stats_path = run_dir / "relay.json"
        relay = self.procs.start("relay", self.plan.wrap(netns.HUB, [
            sys.executable, "-m", "ringfence.relay", "--port", str(netns.RELAY_PORT),
            "--links", str(links), "--stats", str(self.stats_path),
            "--parent-pid", str(os.getpid())]), run_dir / "relay.log", stdout=subprocess.PIPE)
        assert relay.proc.stdout is not None
        line = relay.proc.stdout.readline()  # {"ready": port}, or nothing if it died
        if b"ready" not in line:
            raise RuntimeError(f"the relay did not start; see {run_dir / 'relay.log'}")

    def wrap(self, host: str, cmd: list[str]) -> list[str]:
        return self.plan.wrap(host, cmd)

    def progress(self, item: dict[str, Any]) -> None:
        """At each of the world's progress lines: cut or heal the scheduled partitions."""
        t = (item.get("progress") or {}).get("t")
        if t is None or not self.plan.partitions:
            return
        now = netns.active_partitions(self.plan, float(t))
        for i in sorted(now ^ self.cut):
            on = i in now
            for cmd in netns.partition_commands(self.plan, self.plan.partitions[i], on=on):
                _run(cmd, check=False)
            self.events.append({"kind": "partition" if on else "heal", "t": float(t),
                                "wall": time.time(),
                                "side": sorted(self.plan.partitions[i].side)})
        self.cut = now

    def down(self) -> None:
        """End the relay and every process left in the run's namespaces, delete them."""
        for c in self.procs.children:
            c.signal_group(signal.SIGTERM)
        self.procs.wait_all(3.0)
        self.procs.kill_all()
        if self.made:
            self.counters = {ns: netns.parse_counters(_run(cmd, check=False).stdout)
                             for ns, cmd in netns.counters_commands(self.plan).items()}
            remove_namespaces(self.plan.namespaces)
            self.made = False
        if self.lock is not None:
            _unlock(self.plan.run_id, self.lock)
            self.lock = None

    def report(self) -> dict[str, Any]:
        p = self.plan
        stats = {}
        if self.stats_path is not None and self.stats_path.exists():
            with contextlib.suppress(ValueError):
                stats = json.loads(self.stats_path.read_text()).get("links", {})
        return {"kind": "netns", "addresses": {h: p.address(h) for h in p.hosts},
                "default": vars(p.default),
                "links": {"-".join(sorted(k)): vars(v) for k, v in p.links.items()},
                "partitions": [{"side": sorted(x.side), "start": x.start, "end": x.end}
                               for x in p.partitions],
                "events": self.events, "relay": stats, "iptables": self.counters,
                "removed_leftovers": self.removed}
