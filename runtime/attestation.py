"""Sightings attested by the world: only the sensor can vouch for an obstacle.

In this simulation the world is the sensor. When it tells a robot the obstacles in its range
(the ``tick``'s ``obs``) it adds ``att``: its Ed25519 signature of each, over the run id and the
obstacle's canonical encoding (:func:`canonical`, one function for signer and verifier), made
once per obstacle id (:class:`Attestor`). A robot's shell keeps them (:class:`Attestations`)
and puts them in every ``O_new`` it relays; a receiver's shell drops an ``O_new`` that lacks a
valid attestation for any of its obstacles (``bad_attestation``) before it delivers or forwards
it. So a robot holding robot 1's keys can still say what the world showed it, never an obstacle
the world did not: not a new one, not a real one moved or grown, not one of another run.

The world's public key is ``"world"`` in ``signers.json``; its key ``world.sign.key``
(:func:`runtime.signing.make_signing_keys`). Plain and unsigned runs, and the in-process sim,
neither attest nor check.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric.ed25519 import (
    Ed25519PrivateKey,
    Ed25519PublicKey,
)

from core.model.geometry import Obstacle
from core.wire.codec import DropReason, WireError

DOMAIN = b"ringfence sighting v1\0"  # what an attestation is for (never a relay signature)
_KIND = {"circle": b"c", "polygon": b"p"}


def canonical(o: Obstacle) -> bytes:
    """The bytes an attestation covers: id, kind and the geometry as little-endian float64
    (a circle's centre and radius, a polygon's vertices in order)."""
    if o.kind == "circle":
        geo = np.array([*np.asarray(o.center, float), float(o.radius)], "<f8")
    else:
        geo = np.asarray(o.vertices, "<f8").reshape(-1)
    return _KIND[o.kind] + struct.pack("<qI", int(o.id), geo.size) + geo.tobytes()


class Attestations:
    """The world's attestations for one run: checks them (``world`` its public key), signs
    them with ``key`` (the world's, None: a robot), and keeps the valid ones a robot saw, by
    obstacle id (:meth:`keep`, :meth:`of`)."""

    def __init__(self, run_id: str, world: Ed25519PublicKey | None,
                 key: Ed25519PrivateKey | None = None) -> None:
        self._prefix = DOMAIN + run_id.encode() + b"\0"
        self._world = world if world is not None or key is None else key.public_key()
        self._key = key
        self._signed: dict[int, tuple[bytes, bytes]] = {}  # id -> (canonical, signature)
        self._store: dict[Any, bytes] = {}  # obstacle id -> what I was shown / relayed

    # ------------------------------------------------------------------------- the world

    def sign(self, obstacles: Iterable[Obstacle]) -> tuple[bytes, ...]:
        """The attestation of each obstacle, signed once per id (and again only if the
        obstacle with that id changed)."""
        if self._key is None:
            raise ValueError("these attestations have no signing key")
        out = []
        for o in obstacles:
            c = canonical(o)
            done = self._signed.get(o.id)
            if done is None or done[0] != c:
                done = self._signed[o.id] = (c, self._key.sign(self._prefix + c))
            out.append(done[1])
        return tuple(out)

    # ------------------------------------------------------------------------- a robot

    def valid(self, o: Obstacle, att: Any) -> bool:
        """Whether ``att`` is the world's attestation of exactly ``o`` in this run."""
        if self._world is None or not isinstance(att, bytes) or len(att) != 64:
            return False
        try:
            self._world.verify(att, self._prefix + canonical(o))
        except InvalidSignature:
            return False
        return True

    def check(self, origin: int, obstacles: Sequence[Obstacle], atts: Sequence[Any]) -> None:
        """Raise :class:`WireError` ``BAD_ATTESTATION`` unless every obstacle has the world's
        attestation, in order; keep them (they may be relayed again)."""
        if len(atts) != len(obstacles):
            raise WireError(DropReason.BAD_ATTESTATION, f"O_new of robot {origin}: "
                            f"{len(atts)} attestations for {len(obstacles)} obstacles")
        for o, a in zip(obstacles, atts, strict=True):
            if not self.valid(o, a):
                raise WireError(DropReason.BAD_ATTESTATION,
                                f"O_new of robot {origin}: obstacle {o.id} not the world's")
        for o, a in zip(obstacles, atts, strict=True):
            self._store[o.id] = a

    def keep(self, obstacles: Sequence[Obstacle], atts: Sequence[Any]) -> None:
        """The world's tick told me these (on ``world/to/<me>``, which only the world may put
        on): keep each one's attestation by id."""
        for o, a in zip(obstacles, atts, strict=False):
            if isinstance(a, bytes):
                self._store[o.id] = a

    def of(self, obstacles: Sequence[Obstacle]) -> tuple[bytes, ...]:
        """The attestations kept for these obstacles, in order (an empty one for an obstacle I
        hold none of: the receivers will drop the relay)."""
        return tuple(self._store.get(o.id, b"") for o in obstacles)


def world_attestations(st: Any) -> Attestations | None:
    """The world's attestor of its settings (``run_id``, ``sign_key``): None without a key
    (a plain or unsigned run: nothing attested). Raises :class:`~runtime.flags.OptionError`."""
    from runtime.flags import OptionError
    from runtime.signing import SigningError, load_signing_key

    if not st.sign_key:
        return None
    try:
        return Attestations(st.run_id, None, load_signing_key(st.sign_key))
    except SigningError as e:
        raise OptionError("--sign-key", str(e)) from None


def robot_attestations(st: Any, signed: bool) -> Attestations | None:
    """A robot's check of the world's attestations (``signed``: it checks relay signatures):
    the world's key in ``--signers``; None in an unsigned run or when the signers file holds
    no world key (then no ``O_new`` is checked). Raises :class:`~runtime.flags.OptionError`."""
    from runtime.flags import OptionError
    from runtime.signing import SigningError, load_world_key

    if not signed:
        return None
    try:
        world = load_world_key(st.signers)
    except SigningError as e:
        raise OptionError("--signers", str(e)) from None
    return None if world is None else Attestations(st.run_id, world)
