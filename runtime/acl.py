"""Zenoh access control of a run: who may say and hear what, by certificate common name.

Every process of a run carries the same rules (:func:`access_control`) and enforces them on
each of its links, both ways: ``ingress`` (what a peer may put or declare here) and ``egress``
(what this process sends that peer). The default is deny, so a link whose peer has no
certificate of the run's CA (refused by mutual TLS anyway) or an unknown name carries nothing.

- ``robot<k>`` may put only its own keys (``robot/<k>/state``, ``robot/<k>/relay``,
  ``world/from/<k>``) and declare only its own liveliness token (``alive/<k>/*``); it hears
  the robots' state and relay keys (its neighbours change as robots fail), the world's
  messages to itself (``world/to/<k>``) and the robots' tokens.
- ``world`` may put only ``world/to/*``; it hears ``world/from/*`` and the tokens.
- In the ``ring`` topology every process is a router and the world's links carry the robots'
  traffic to each other across a gap of dead robots (``runtime.session``): there the world
  may also forward any key of the run (``relay_world``). A robot forwards nothing another
  robot needs: its neighbours are linked to it directly or reached through the world.
"""

from __future__ import annotations

from typing import Any

from core.wire.keys import RunKeys

DATA = ["put", "delete"]
LIVELINESS = ["liveliness_token"]
LOOKING = ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"]
ALL = [*DATA, *LIVELINESS, *LOOKING, "query", "declare_queryable", "reply"]


def _rule(rid: str, messages: list[str], flow: str, keys: list[str]) -> dict[str, Any]:
    return {"id": rid, "messages": messages, "flows": [flow], "permission": "allow",
            "key_exprs": keys}


def _robot_rules(p: str, k: int) -> list[dict[str, Any]]:
    own = [f"{p}/robot/{k}/state", f"{p}/robot/{k}/relay", f"{p}/world/from/{k}"]
    hears = [f"{p}/robot/*/state", f"{p}/robot/*/relay", f"{p}/world/to/{k}"]
    tokens = [f"{p}/alive/*/*"]
    n = f"robot{k}"
    return [
        _rule(f"{n}-says", DATA, "ingress", own),
        _rule(f"{n}-token", LIVELINESS, "ingress", [f"{p}/alive/{k}/*"]),
        _rule(f"{n}-looks", ["declare_subscriber"], "ingress", hears),
        _rule(f"{n}-looks-alive", ["declare_liveliness_subscriber", "liveliness_query"],
              "ingress", tokens),
        _rule(f"{n}-answers", ["reply"], "ingress", [f"{p}/alive/{k}/*"]),
        _rule(f"{n}-hears", DATA, "egress", hears),
        _rule(f"{n}-hears-alive", [*LIVELINESS, "reply"], "egress", tokens),
        # what others look for that robot k may answer: its own keys, the world's intake
        _rule(f"{n}-asked", ["declare_subscriber"], "egress", [*own, f"{p}/world/from/*"]),
        _rule(f"{n}-asked-alive", ["declare_liveliness_subscriber", "liveliness_query"],
              "egress", tokens),
    ]


def _world_rules(p: str, relay_world: bool) -> list[dict[str, Any]]:
    if relay_world:
        return [_rule(f"world-relays-{flow}", ALL, flow, [f"{p}/**"])
                for flow in ("ingress", "egress")]
    tokens = [f"{p}/alive/*/*"]
    return [
        _rule("world-says", DATA, "ingress", [f"{p}/world/to/*"]),
        _rule("world-looks", ["declare_subscriber"], "ingress", [f"{p}/world/from/*"]),
        _rule("world-looks-alive", ["declare_liveliness_subscriber", "liveliness_query"],
              "ingress", tokens),
        _rule("world-hears", DATA, "egress", [f"{p}/world/from/*"]),
        _rule("world-hears-alive", [*LIVELINESS, "reply"], "egress", tokens),
        _rule("world-asked", ["declare_subscriber"], "egress", [f"{p}/world/to/*"]),
        _rule("world-asked-alive", ["declare_liveliness_subscriber", "liveliness_query"],
              "egress", tokens),
    ]


def access_control(run_id: str, robots: int, *, relay_world: bool = False,
                   bound: bool = True) -> dict[str, Any]:
    """The ``access_control`` section of every process's Zenoh config for a run of ``robots``
    robots (ids ``0 … robots-1``), subjects by certificate common name: ``robot<k>@<run id>``
    (``bound``: the run's own certificates, :func:`runtime.credentials.cert_name`), else
    ``robot<k>`` (hand-made certificates of a CA of one's own, bound to no run)."""
    p = RunKeys(run_id).prefix
    rules, subjects, policies = _world_rules(p, relay_world), [], []

    def cn(name: str) -> str:
        return f"{name}@{run_id}" if bound else name

    subjects.append({"id": "world", "cert_common_names": [cn("world")]})
    policies.append({"id": "world", "subjects": ["world"], "rules": [r["id"] for r in rules]})
    for k in range(robots):
        mine = _robot_rules(p, k)
        rules += mine
        subjects.append({"id": f"robot{k}", "cert_common_names": [cn(f"robot{k}")]})
        policies.append({"id": f"robot{k}", "subjects": [f"robot{k}"],
                         "rules": [r["id"] for r in mine]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}
