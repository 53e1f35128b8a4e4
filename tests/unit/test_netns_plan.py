"""The plan of ``--hosts netns`` (runtime/netns.py), the relay's delay rule and the option
checks: pure, no root."""

from __future__ import annotations

import os

import pytest

from ringfence.hosts import hosts_for
from ringfence.relay import deliver_at
from runtime import netns
from runtime.flags import OptionError
from runtime.netns import Impairment, Partition
from runtime.options import RunOptions


def _plan(**kw):
    return netns.make_plan("abc-1", 3, **kw)


def test_names_carry_the_run_id_and_addresses_stay_in_the_subnet() -> None:
    p = _plan()
    assert p.hosts == ("world", "r0", "r1", "r2")
    assert p.namespaces == ["rfn-abc-1-hub", "rfn-abc-1-world", "rfn-abc-1-r0", "rfn-abc-1-r1",
                            "rfn-abc-1-r2"]
    addrs = [p.address(h) for h in ("hub", *p.hosts)]
    assert addrs == ["10.201.0.1", "10.201.0.2", "10.201.0.10", "10.201.0.11", "10.201.0.12"]
    assert all(netns.SUBNET.overlaps(netns.ipaddress.ip_network(a)) for a in addrs)
    assert p.endpoint("r1") == "tls/10.201.0.11:7447"
    assert p.wrap("r0", ["python", "-m", "agent"]) == [
        "ip", "netns", "exec", "rfn-abc-1-r0", "python", "-m", "agent"]


def test_setup_makes_everything_inside_the_runs_namespaces() -> None:
    p = _plan(default=Impairment(20, 10, 0.02))
    cmds = netns.setup_commands(p)
    assert cmds[:5] == [["ip", "netns", "add", ns] for ns in p.namespaces]
    for c in cmds[5:]:  # never the machine's own namespace: -n NS, netns exec NS, or netns NS
        joined = " ".join(c)
        assert "rfn-abc-1-" in joined, joined
    veths = [c for c in cmds if "veth" in c]
    assert len(veths) == 4 and all(c[c.index("netns") + 1] == p.hub for c in veths)
    redirect = [c for c in cmds if "REDIRECT" in c]
    assert len(redirect) == 1 and redirect[0][3] == p.hub
    loss = [c for c in cmds if "statistic" in c]
    assert len(loss) == 6 * 4  # 6 pairs, 2 directions, 2 places each
    counts = [c for c in cmds if c[-2:] == ["-j", netns.COUNT]]  # each loss rule's draws
    assert counts == [[*c[:c.index("statistic") - 1], "-j", netns.COUNT] for c in loss]
    assert all(c[c.index("--probability") + 1] == "0.02" for c in loss)


def test_per_link_impairment_and_relay_table() -> None:
    pair, imp = netns.parse_link("world-2=50/20/0.1")
    assert pair == frozenset(("world", "r2")) and imp == Impairment(50, 20, 0.1)
    p = _plan(default=Impairment(20, 10, 0.0), links={pair: imp})
    table = p.relay_links()
    assert table["10.201.0.2-10.201.0.12"] == {"delay_ms": 50, "jitter_ms": 20}
    assert table["10.201.0.12-10.201.0.2"] == {"delay_ms": 50, "jitter_ms": 20}
    assert table["10.201.0.10-10.201.0.11"] == {"delay_ms": 20, "jitter_ms": 10}
    loss = [c for c in netns.setup_commands(p) if "statistic" in c]
    assert len(loss) == 4  # only the one lossy link
    for bad in ("world-world=1/0/0", "a-b", "1-2=5/10/0"):
        with pytest.raises(ValueError):
            netns.parse_link(bad)
    with pytest.raises(ValueError):
        netns.make_plan("x", 3, links={frozenset(("r0", "r7")): imp})


def test_partition_cuts_and_heals_the_same_rules() -> None:
    part = Partition.parse("1,2@10+5")
    assert part == Partition(frozenset(("r1", "r2")), 10.0, 5.0) and part.end == 15.0
    p = _plan(partitions=[part])
    on = netns.partition_commands(p, part, on=True)
    off = netns.partition_commands(p, part, on=False)
    assert len(on) == len(off) == 2 * 1 * 2 * 2  # (r1, r2) x r0, 2 directions, 2 places
    assert all(c[6:9] == ["-I", netns.CHAIN, "1"] for c in on)
    assert [c[9:] for c in on] == [c[8:] for c in off]
    assert not any("statistic" in c for c in on)
    assert netns.active_partitions(p, 9.9) == set()
    assert netns.active_partitions(p, 10.0) == {0}
    assert netns.active_partitions(p, 15.0) == set()
    assert part.cut(p.hosts) == [("r1", "r0"), ("r2", "r0")]  # the world stays linked
    world = Partition.parse("world-2@12+2")
    assert world.side == {"world"} and world.other == {"r2"}
    assert world.cut(p.hosts) == [("world", "r2")]
    assert Partition.parse("world@1+1").cut(p.hosts) == [("world", h) for h in ("r0", "r1", "r2")]
    for bad in ("1@x", "@1+2", "1@2+0", "1-1@2+1", "1-@2+1"):
        with pytest.raises(ValueError):
            Partition.parse(bad)
    with pytest.raises(ValueError):
        netns.make_plan("x", 3, partitions=[Partition.parse("5@1+1")])


def test_leftovers_are_found_by_run_id_and_teardown_deletes_the_hub_last() -> None:
    listing = ["rfn-old-1-hub (id: 3)", "rfn-old-1-r0", "rfn-old-1-world", "other-ns",
               "rfn-x-r12 (id: 7)", ""]
    assert netns.runs_of(listing) == {"old-1": ["rfn-old-1-hub", "rfn-old-1-r0",
                                                "rfn-old-1-world"], "x": ["rfn-x-r12"]}
    cmds = netns.teardown_commands(["rfn-a-hub", "rfn-a-world", "rfn-a-r0"])
    assert cmds[-1] == ["ip", "netns", "del", "rfn-a-hub"] and len(cmds) == 3


def test_counters_parse() -> None:
    text = """Chain INPUT (policy ACCEPT 0 packets, 0 bytes)
    pkts      bytes target     prot opt in     out     source               destination
    1000    90000 RFLINK     all  --  *      *       0.0.0.0/0            0.0.0.0/0

Chain RFLINK (1 references)
    pkts      bytes target     prot opt in     out     source               destination
     600    60000 RFCOUNT    all  --  *      *       10.201.0.10          0.0.0.0/0
      12     1200 DROP       all  --  *      *       10.201.0.10          0.0.0.0/0
       8      800 DROP       all  --  *      *       10.201.0.11          0.0.0.0/0
"""
    assert netns.parse_counters(text) == {"packets": 1000, "lossy": 600, "dropped": 20}


def test_relay_delay_keeps_order_within_the_band() -> None:
    assert deliver_at(1.0, 0.0, 20, 10, 0.5) == pytest.approx(1.020)
    assert deliver_at(1.0, 0.0, 20, 10, 0.0) == pytest.approx(1.010)
    assert deliver_at(1.0, 0.0, 20, 10, 0.999999) == pytest.approx(1.030, abs=1e-6)
    assert deliver_at(1.0, 1.05, 20, 10, 0.0) == 1.05  # never before the chunk ahead
    assert deliver_at(2.0, 0.0, 0, 0, 0.7) == 2.0


def test_options_need_netns_and_root() -> None:
    with pytest.raises(OptionError, match="--link-loss"):
        hosts_for(RunOptions("c.toml", link_loss=0.1), "x", 3)
    assert hosts_for(RunOptions("c.toml"), "x", 3) is None
    with pytest.raises(OptionError, match="--listen"):
        hosts_for(RunOptions("c.toml", hosts="netns", listen=["tls/1.2.3.4:5"]), "x", 3)
    with pytest.raises(OptionError, match="--partition"):
        hosts_for(RunOptions("c.toml", hosts="netns", partition=["9@1+1"]), "x", 3)
    with pytest.raises(OptionError, match="--link-jitter-ms"):
        hosts_for(RunOptions("c.toml", hosts="netns", link_delay_ms=5, link_jitter_ms=6),
                  "x", 3)
    if os.geteuid() != 0:
        with pytest.raises(OptionError, match="needs root"):
            hosts_for(RunOptions("c.toml", hosts="netns"), "x", 3)


def test_no_root_is_a_clear_exit_2(monkeypatch: pytest.MonkeyPatch) -> None:
    from ringfence import hosts

    monkeypatch.setattr(hosts.os, "geteuid", lambda: 1000)
    with pytest.raises(OptionError, match="needs root"):
        hosts.check_machine()
