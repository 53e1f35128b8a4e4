"""The ringfence image for real: the world and 3 robots, each in its own podman container on a
dedicated bridge network, play ``configs/small.toml`` (lockstep); one robot container is
``podman kill``-ed mid-mission; the world's summary must show the ring rewired around it and the
mission completed.

The image is built with ``scripts/build-image.sh`` (on the local base image of
``scripts/make-base-image.sh``, from the cached wheel dir: offline); the runtime and limits come
from ``scripts/containers.conf`` (``CONTAINERS_CONF``), the one place for them. Robots connect
to the world by name (``tcp/world:7447``, a network alias) and listen on their container's
address; gossip meshes them (multicast does not cross the bridge). Every link is mutual TLS
with the run's access control: each container mounts its own credentials read-only at ``/tls``
(``runtime.credentials.per_process_dirs``, as ``scripts/compose.py`` makes them, owned by
the image's user).

Every container and the network made here are removed afterwards, pass or fail (the image
stays, tagged ``localhost/ringfence:test-cache``, as the build cache); each container also runs
under ``timeout`` so that even a test killed hard leaves nothing running for long. Skipped
where podman is absent or unusable (not root, ``podman info`` fails) or where there is no base
image and no way to make one.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from core.model.config import load
from core.model.mission import token_holder
from runtime.credentials import mounted_flags, per_process_dirs

ROOT = Path(__file__).resolve().parents[2]
CONFIG = "configs/small.toml"  # inside the image (WORKDIR /opt/ringfence)
SCEN = load(ROOT / CONFIG)
ROBOTS = 3
ROSTER = list(range(ROBOTS))
TIME_LIMIT = 60.0  # mission s (the mission takes ~33 s; lockstep runs at >= 10x real time)
KILL_AFTER = 5.0  # mission s: the victim is killed at the first progress line at or after this
CONTAINER_TIMEOUT = 300  # wall s: `timeout` inside every container, a backstop
IMAGE_UID = 1000  # the image's user `ringfence` (Dockerfile): it reads its key
CACHE_TAG = "localhost/ringfence:test-cache"
BASE_IMAGE = os.environ.get("RINGFENCE_BASE_IMAGE", "localhost/ringfence-base:bookworm")
ENV = {**os.environ,
       "CONTAINERS_CONF": os.environ.get("CONTAINERS_CONF",
                                         str(ROOT / "scripts" / "containers.conf"))}

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]


def podman(*args: str, check: bool = True, timeout: float = 120.0,
           capture: bool = True) -> subprocess.CompletedProcess[str]:
    """``podman ARGS`` with the repository's containers.conf."""
    res = subprocess.run(["podman", *args], env=ENV, text=True, timeout=timeout,
                         stdout=subprocess.PIPE if capture else None,
                         stderr=subprocess.PIPE if capture else None)
    if check and res.returncode != 0:
        raise AssertionError(f"podman {' '.join(args)} failed ({res.returncode}): "
                             f"{(res.stderr or '').strip()[-2000:]}")
    return res


def _unusable() -> str | None:
    """Why the test cannot run here (None if it can)."""
    if shutil.which("podman") is None:
        return "podman is not installed (apt-get install podman runc slirp4netns uidmap)"
    if os.geteuid() != 0:
        return "podman needs root here (rootless podman is not set up in this sandbox)"
    try:
        info = podman("info", "--format", "{{.Host.OCIRuntime.Name}}", check=False, timeout=60)
    except (OSError, subprocess.TimeoutExpired) as err:
        return f"podman info failed: {err}"
    if info.returncode != 0:
        return f"podman is not usable: {info.stderr.strip()[-300:]}"
    if podman("image", "exists", BASE_IMAGE, check=False).returncode != 0 and (
            shutil.which("debootstrap") is None):
        return (f"no base image {BASE_IMAGE} and no debootstrap to make one "
                "(scripts/make-base-image.sh)")
    return None


def _cgroup_parent() -> list[str]:
    """``--cgroup-parent`` of this process's memory cgroup (cgroup v1), so the containers stay
    inside the test's cgroup; RINGFENCE_CGROUP_PARENT overrides it ("" = none)."""
    if "RINGFENCE_CGROUP_PARENT" in os.environ:
        cg = os.environ["RINGFENCE_CGROUP_PARENT"]
        return ["--cgroup-parent", cg] if cg else []
    try:
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            _, controllers, path = line.split(":", 2)
            if "memory" in controllers.split(",") and path not in ("", "/"):
                return ["--cgroup-parent", path]
    except OSError:
        pass
    return []


class Cluster:
    """The containers and the network of one containerized run; ``close`` removes them all."""

    def __init__(self, image: str, run_id: str, out: Path) -> None:
        self.image, self.run_id, self.out = image, run_id, out
        self.network = f"{run_id}-net"
        self.label = f"ringfence.test={run_id}"
        self.names: list[str] = []
        self.cgroup = _cgroup_parent()
        self._logs: subprocess.Popen[str] | None = None

    def create_network(self) -> None:
        podman("network", "create", "--label", self.label, self.network)

    def run(self, name: str, *args: str, alias: str | None = None,
            tls: Path | None = None) -> str:
        """Start container ``<run id>-<name>`` (detached) running ``python3 -m ARGS``, with
        ``tls`` (a process's credentials directory) mounted read-only at ``/tls``."""
        cname = f"{self.run_id}-{name}"
        self.names.append(cname)
        podman("run", "-d", "--name", cname, "--label", self.label, "--network", self.network,
               *(["--network-alias", alias] if alias else []), *self.cgroup,
               "-v", f"{self.out}:/out", *(["-v", f"{tls}:/tls:ro"] if tls else []),
               "--entrypoint", "timeout", self.image,
               "-s", "KILL", str(CONTAINER_TIMEOUT), "python3", "-m", *args)
        return cname

    def follow(self, name: str) -> Iterator[dict[str, Any]]:
        """The JSON lines container ``name`` prints on stdout, as they come."""
        self._logs = subprocess.Popen(["podman", "logs", "-f", name], env=ENV, text=True,
                                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        assert self._logs.stdout is not None
        for line in self._logs.stdout:
            try:
                item = json.loads(line)
            except ValueError:
                continue
            if isinstance(item, dict):
                yield item

    def exit_code(self, name: str) -> int:
        res = podman("inspect", "--format", "{{.State.ExitCode}}", name)
        return int(res.stdout.strip())

    def save_logs(self) -> None:
        for name in self.names:
            res = podman("logs", name, check=False)
            (self.out / f"{name}.log").write_text((res.stdout or "") + (res.stderr or ""))

    def close(self) -> None:
        """Remove every container and the network (each step tolerates what is already gone)."""
        if self._logs is not None and self._logs.poll() is None:
            self._logs.kill()
            self._logs.wait()
        if self.names:
            podman("rm", "-f", "-t", "0", "--ignore", *self.names, check=False, timeout=120)
        labelled = podman("ps", "-aq", "--filter", f"label={self.label}", check=False)
        for cid in (labelled.stdout or "").split():
            podman("rm", "-f", "-t", "0", cid, check=False)
        podman("network", "rm", "-f", self.network, check=False)


@pytest.fixture(scope="module")
def image(tmp_path_factory: pytest.TempPathFactory) -> str:
    """The id of the image built from this checkout.

    It is tagged ``localhost/ringfence:test-cache`` (kept: it holds the dependency layer, so the
    next run only rebuilds the source layer) and run by id, so a concurrent build of the same
    tag from another checkout cannot swap it under the test.
    """
    why = _unusable()
    if why:
        pytest.skip(why)
    iidfile = tmp_path_factory.mktemp("image") / "iid"
    t0 = time.monotonic()
    res = subprocess.run([str(ROOT / "scripts" / "build-image.sh"), "--iidfile", str(iidfile)],
                         env={**ENV, "RINGFENCE_IMAGE": CACHE_TAG}, text=True,
                         capture_output=True, timeout=900)
    assert res.returncode == 0, f"build-image.sh failed:\n{res.stdout}\n{res.stderr}"
    print(f"image built in {time.monotonic() - t0:.0f} s: {res.stdout.strip()}")
    return iidfile.read_text().strip()


def test_kill_robot_container_ring_rewires_and_mission_completes(image: str,
                                                                  tmp_path: Path) -> None:
    run_id = "rf" + uuid.uuid4().hex[:12]
    out = tmp_path / "out"
    out.mkdir()
    out.chmod(0o777)  # the containers run as the image's user `ringfence`
    seed = SCEN.seed
    holder = token_holder(seed, ROSTER)
    victim = next(r for r in ROSTER if r != holder)  # (no token regeneration yet)
    survivors = [r for r in ROSTER if r != victim]
    common = ["--config", CONFIG, "--run-id", run_id, "--robots", str(ROBOTS),
              "--seed", str(seed), "--clock", "lockstep", "--out", "/out"]
    creds = tmp_path / "credentials"
    per_process_dirs(creds, ROBOTS, owner=IMAGE_UID)
    cluster = Cluster(image, run_id, out)
    try:
        cluster.create_network()
        world = cluster.run("world", "world", *common, "--listen", "tls/0.0.0.0:7447",
                            *mounted_flags("world"), "--time-limit", str(TIME_LIMIT),
                            "--tick-deadline", "5", "--startup-timeout", "120", alias="world",
                            tls=creds / "world")
        agents = {r: cluster.run(f"agent{r}", "agent", *common, "--id", str(r),
                                 "--connect", "tls/world:7447", "--listen", "tls/0.0.0.0:7447",
                                 *mounted_flags(f"robot{r}"),
                                 tls=creds / f"robot{r}")
                  for r in ROSTER}

        # kill the victim's container once the mission is under way
        killed_at: list[float] = []

        def watch() -> None:
            for item in cluster.follow(world):
                p = item.get("progress")
                if not killed_at and p and p.get("t", 0.0) >= KILL_AFTER:
                    killed_at.append(p["t"])
                    podman("kill", agents[victim])

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        res = podman("wait", world, timeout=CONTAINER_TIMEOUT + 30)
        watcher.join(timeout=10)
        for name in agents.values():
            podman("wait", name, timeout=60)
        cluster.save_logs()
        where = f"(logs in {out})"

        assert killed_at, f"the world never reported t >= {KILL_AFTER} {where}"
        assert int(res.stdout.strip()) == 0, f"world exit code {res.stdout.strip()} {where}"
        codes = {r: cluster.exit_code(name) for r, name in agents.items()}
        assert codes[victim] in (137, -9), f"victim {victim} was not SIGKILLed: {codes}"
        assert all(codes[r] == 0 for r in survivors), f"robot exit codes {codes} {where}"

        s = json.loads((out / "world-summary.json").read_text())
        assert s["run_id"] == run_id
        assert s["reached_goal"], f"goal not reached: {s['end_reason']} {where}"
        assert s["end_reason"] == "goal"
        assert s["collisions"] == 0
        assert s["robots_alive"] == len(survivors)
        failures = {f["robot"]: f for f in s["failures"]}
        assert set(failures) == {victim}, f"failures {s['failures']}"
        f = failures[victim]
        assert f["kind"] == "lost"  # seen through Zenoh liveliness, not a signal of the world
        assert f["t"] >= KILL_AFTER and f["t"] < s["mission_time"]
        # both of the victim's neighbours (with 3 robots: both survivors) rewired around it
        assert set(f["rewired_by"]) == {str(r) for r in survivors}, f"rewired_by {f}"
        for rid, rw in f["rewired_by"].items():  # new = [prev, next]: the other survivor
            other = next(r for r in survivors if r != int(rid))
            assert rw["new"] == [other, other], f"robot {rid} rewired to {rw['new']}"
        for r in survivors:
            report = json.loads((out / f"agent-{r}.json").read_text())
            assert report, f"empty report of robot {r}"
        print(f"killed robot {victim} at t={killed_at[0]:.2f}; goal at "
              f"t={s['mission_time']:.2f}, wall {s['mission_wall']:.1f} s")
    finally:
        try:
            cluster.save_logs()
        finally:
            cluster.close()
        left = podman("ps", "-aq", "--filter", f"label={cluster.label}", check=False)
        assert not left.stdout.strip(), f"containers left: {left.stdout}"
        nets = podman("network", "ls", "-q", "--filter", f"name={cluster.network}", check=False)
        assert not nets.stdout.strip(), f"network left: {nets.stdout}"
