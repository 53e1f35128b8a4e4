"""Identity at the transport (issue 18 item 1): each run's own credentials, mutual TLS on every
link, Zenoh access control by certificate common name.

Against real runs of ``configs/small.toml`` (lockstep, both topologies): sessions without the
run's credentials (none at all, a certificate of another CA claiming ``robot2``, plain TCP on
the TLS port) put forged ticks, stops, plans, states and liveliness tokens and hear nothing;
a session holding robot 1's credentials puts the same on robot 2's keys and the world's, and
the access control drops every one. Every forged payload is one a receiver would have to
count (garbage, a forged ``stop``, a plan relay with a bad body), so "nothing counted" means
"nothing arrived". A garbage state on robot 1's own key is the control: robot 1's neighbours
count it, so the attacker was linked and heard. The outcome is the in-process sim's (the same
mission, every robot every tick), nothing adopted, nothing rejected.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh

from core.wire import codec as wire
from core.wire import messages as msg
from core.wire.keys import RunKeys
from runtime.acl import access_control
from runtime.credentials import load_ca, make_credentials, process_name
from tests.helpers.compare import ROSTER, assert_same_as_sim, sim_of
from tests.helpers.hostile import GARBAGE, endpoint_of, finished, robot_identity, stop
from tests.helpers.hostile import session as _session
from tests.helpers.hostile import wait_for as _wait_for
from tests.helpers.runs import ROOT, Run, Runner

SETTLE = 20.0  # mission s after the goal: the attack is over well before the run ends


def _forge(z: zenoh.Session, keys: RunKeys, robots: list[int]) -> None:
    """Put on every key of ``robots`` and of the world: garbage, a forged tick and stop from
    the world, a plan relay; declare their liveliness tokens (and a malformed one)."""
    block = zenoh.CongestionControl.BLOCK
    plan = wire.encode("relay", {"o": robots[0], "i": "forged", "q": 0, "h": 0, "k": "plan",
                                 "b": {"id": [2**53, 2**53, 1]}}, sender=robots[0], seq=10**6)
    for rid in ROSTER:
        to = keys.world_to(rid)
        z.put(to, GARBAGE, congestion_control=block)
        z.put(to, wire.encode(msg.TICK, {"k": 2**62}, sender=msg.WORLD, seq=10**6),
              congestion_control=block)
        z.put(to, wire.encode(msg.STOP, {}, sender=msg.WORLD, seq=10**6 + 1),
              congestion_control=block)
    tokens = [z.liveliness().declare_token(f"{keys.prefix}/alive/00/forged")]
    for rid in robots:
        for key in (keys.state(rid), keys.relay(rid), keys.world_from(rid)):
            z.put(key, GARBAGE, congestion_control=block)
        z.put(keys.relay(rid), plan, congestion_control=block)
        tokens.append(z.liveliness().declare_token(keys.alive(rid, "forged")))
    time.sleep(0.3)
    for t in tokens:
        t.undeclare()


def _attacked_run(runner: Runner, topology: str) -> tuple[Run, dict[str, Any]]:
    """A run of small.toml attacked once every robot is up; what the attackers saw."""
    run_id = runner.new_id()
    cmd, d = runner.command(run_id, "--topology", topology, "--settle", str(SETTLE))
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    keys = RunKeys(run_id)
    seen: dict[str, Any] = {}
    try:
        _wait_for(d / "manifest.json", proc)
        endpoint = endpoint_of(d)
        robot = {r: robot_identity(d, r) for r in (1, 3)}
        other = make_credentials(runner.tmp / "other-ca", ["robot2"])["robot2"]
        with (_session(endpoint, robot[1]) as z1, _session(endpoint, robot[1]) as z1f,
              _session(endpoint, robot[3]) as z3):
            tokens: list[str] = []
            z3.liveliness().declare_subscriber(f"{keys.prefix}/alive/*/*",
                                               lambda s: tokens.append(str(s.key_expr)),
                                               history=True)
            deadline = time.monotonic() + 90
            while {t.split("/")[3] for t in tokens} < {str(r) for r in ROSTER}:
                assert time.monotonic() < deadline, "the robots did not come up"
                assert proc.poll() is None
                time.sleep(0.1)
            heard1: list[str] = []
            for key in (keys.state(0), f"{keys.prefix}/robot/*/state", keys.world_to(1),
                        keys.world_to(2),
                        keys.world_from_all(), f"{keys.prefix}/**"):
                z1.declare_subscriber(key, lambda s: heard1.append(str(s.key_expr)))
            _forge(z1f, keys, [2])  # robot 1's identity speaking for robot 2 and the world
            z1f.put(keys.state(1), GARBAGE)  # ... and for itself: the control
            foreign: dict[str, list[str]] = {}
            for name, ep, ident in (("no credentials", endpoint, None),
                                    ("another CA", endpoint, other),
                                    ("plain tcp", endpoint.replace("tls/", "tcp/"), None)):
                # (one session listens, another speaks: a session hears its own puts)
                with _session(ep, ident) as zl, _session(ep, ident) as zf:
                    heard: list[str] = []
                    zl.declare_subscriber(f"{keys.prefix}/**",
                                          lambda s, h=heard: h.append(str(s.key_expr)))
                    zl.liveliness().declare_subscriber(f"{keys.prefix}/alive/**",
                                                       lambda s, h=heard: h.append(
                                                           str(s.key_expr)), history=True)
                    _forge(zf, keys, [1, 2])
                    foreign[name] = heard + [f"linked to {p}" for z in (zl, zf)
                                             for p in [*z.info.peers_zid(),
                                                       *z.info.routers_zid()]]
            states = len(heard1)  # the run still ticks after the attack: it met a live run
            time.sleep(0.2)
            seen = {"foreign": foreign, "robot1 heard": set(heard1), "tokens": set(tokens),
                    "live after the attack": len(heard1) > states}
        _, err = proc.communicate(timeout=150)
    finally:
        stop(proc)
    return finished(proc, d, err), seen


@pytest.mark.parametrize("topology", ["ring", "mesh"])
def test_forgeries_without_and_with_credentials_get_nothing_through(
        runner: Runner, tmp_path: Path, topology: str) -> None:
    run, seen = _attacked_run(runner, topology)
    s = run.summary
    run.ok()
    assert seen["live after the attack"]  # (else the attack met a run that had ended)
    keys = RunKeys(s["run_id"])
    for name, heard in seen["foreign"].items():  # never linked: heard nothing, no peer
        assert heard == [], (name, heard)
    # robot 1's identity hears robots' states and relays and the world's words to robot 1 only
    for key in seen["robot1 heard"]:
        parsed = keys.parse_robot(key)
        assert parsed is not None or key == keys.world_to(1), key
    assert any(keys.parse_robot(k) for k in seen["robot1 heard"])
    # the liveliness tokens are the robots' own, none forged
    assert not [t for t in seen["tokens"] if "forged" in t]
    assert {keys.parse_alive(t)[0] for t in seen["tokens"]} == set(ROSTER)  # type: ignore[index]
    # nothing forged arrived anywhere: only the control, counted by robot 1's neighbours
    assert s["world_drops"] == {}
    assert s["drops"] == {"0": {"malformed": 1}, "2": {"malformed": 1}, "1": {}, "3": {},
                          "4": {}}, s["drops"]
    for r in ROSTER:
        rep = s["agents"][str(r)]
        assert rep["stats"]["rejected"] == {}
        assert rep["plan"] == s["plans"][-1]["id"]
    assert all(p["id"][0] < 2**53 for p in s["plans"])
    assert_same_as_sim(run, *sim_of(tmp_path, settle=SETTLE))  # the outcome, every robot every tick
    assert not list((run.run_dir / "credentials").glob("*.key"))  # removed at the end


# ------------------------------------------------------------------------------ the parts


def test_credentials_are_per_process_and_private(tmp_path: Path) -> None:
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    names = [process_name(None), *(process_name(r) for r in range(3))]
    ids = make_credentials(tmp_path / "c", names)
    assert stat.S_IMODE(os.stat(tmp_path / "c").st_mode) == 0o700
    ca = x509.load_pem_x509_certificate(Path(ids["world"].ca).read_bytes())
    for name in names:
        assert stat.S_IMODE(os.stat(ids[name].key).st_mode) == 0o600
        cert = x509.load_pem_x509_certificate(Path(ids[name].cert).read_bytes())
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        assert cn == name and cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
    assert not list((tmp_path / "c").glob("ca.key"))  # the run CA's key is never written


def test_a_ca_of_ones_own(tmp_path: Path) -> None:
    from runtime.credentials import main

    assert main([str(tmp_path / "mine"), "--name", "robot7"]) == 0
    ca = load_ca(str(tmp_path / "mine" / "ca.pem"), str(tmp_path / "mine" / "ca.key"))
    ids = make_credentials(tmp_path / "run", ["world"], ca=ca)
    assert Path(ids["world"].ca).read_bytes() == (tmp_path / "mine" / "ca.pem").read_bytes()
    with pytest.raises(ValueError, match="not the private key"):
        wrong = tmp_path / "wrong.key"
        wrong.write_bytes((tmp_path / "mine" / "robot7.key").read_bytes())
        load_ca(str(tmp_path / "mine" / "ca.pem"), str(wrong))
    assert main([str(tmp_path / "x"), "--name", "robotx"]) == 2


def test_access_control_gives_each_identity_its_own_keys() -> None:
    acl = access_control("r1", 3)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    says = {p["subjects"][0]: [rules[i] for i in p["rules"]
                               if "put" in rules[i]["messages"]
                               and rules[i]["flows"] == ["ingress"]]
            for p in acl["policies"]}
    assert [k for r in says["robot2"] for k in r["key_exprs"]] == [
        "ringfence/r1/robot/2/state", "ringfence/r1/robot/2/relay", "ringfence/r1/world/from/2"]
    assert [k for r in says["world"] for k in r["key_exprs"]] == ["ringfence/r1/world/to/*"]
    for p in acl["policies"]:  # every policy is one subject's, known by its certificate
        (subject,) = p["subjects"]
        assert {"id": subject, "cert_common_names": [f"{subject}@r1"]} in acl["subjects"]
    unbound = access_control("r1", 3, bound=False)  # (hand-made certificates, no --run-id)
    assert {"id": "robot2", "cert_common_names": ["robot2"]} in unbound["subjects"]
    relay = access_control("r1", 3, relay_world=True)  # ring: the world's router forwards
    assert [r["key_exprs"] for r in relay["rules"] if r["id"].startswith("world")] == [
        ["ringfence/r1/**"], ["ringfence/r1/**"]]


def test_compose_links_over_tls_and_mounts_each_service_its_own_key(tmp_path: Path) -> None:
    out, creds = tmp_path / "compose.yaml", tmp_path / "creds"
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "compose.py"), "3", "-o",
                          str(out), "--credentials", str(creds)], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    text = out.read_text()
    assert "tcp/" not in text
    for name in ("world", "robot0", "robot1", "robot2"):
        # (its relay signing key; the world's attests its sightings)
        assert sorted(p.name for p in (creds / name).iterdir()) == sorted([
            "ca.pem", f"{name}.key", f"{name}.pem", f"{name}.sign.key", "signers.json"])
        if name != "world":
            assert f'"--sign-key", "/tls/{name}.sign.key", "--signers", "/tls/signers.json"' \
                in text
        else:
            assert '"--sign-key", "/tls/world.sign.key"' in text
        assert f'"./compose-credentials/{name}:/tls:ro"' in text
        assert f'"--tls-cert", "/tls/{name}.pem", "--tls-key", "/tls/{name}.key"' in text
    assert text.count('"--tls-ca", "/tls/ca.pem"') == 4
    cas = {(creds / n / "ca.pem").read_bytes() for n in ("world", "robot0", "robot1", "robot2")}
    assert len(cas) == 1  # one CA for the whole compose run
    signers = {(creds / n / "signers.json").read_bytes() for n in ("world", "robot0", "robot2")}
    one = signers.pop()
    assert not signers and b"robot2" in one and b"world" in one  # every public key, in each
