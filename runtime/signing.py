"""Relay signatures: every robot's Ed25519 key, and the seal a relay carries round the ring.

A relayed message travels from its origin through other robots (docs/protocol.md, "The
relay"); the transport (mutual TLS and the access control, :mod:`runtime.acl`) proves only who
published *this copy*, on whose key. So the origin signs the exact bytes of what it relays
(:func:`core.wire.relay.signed_part`: origin, incarnation, seq, kind, target and body; not the
hop count, which each forwarder changes), and every robot checks that signature against the
origin's public key before it acts on the relay or forwards it (:class:`RelaySeal`). A robot
holding robot 1's key cannot make a relay of robot 2's: not a new one, not one of robot 2's
with a changed body, origin or incarnation.

Keys: :func:`make_signing_keys` writes ``robot<k>.sign.key`` (PKCS#8 PEM, mode 0600, deleted
with the TLS keys at the end of a run: they end in ``.key``) and the public keys of every robot
in one file, ``signers.json`` (``{"robot<k>": "<hex of the raw 32-byte key>"}``), beside
``ca.pem``. Signing and checking are a shell's part: the pure core and the in-process sim never
sign (every robot there is the sim's own).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization as ser
from cryptography.hazmat.primitives.asymmetric.ed25519 import (
    Ed25519PrivateKey,
    Ed25519PublicKey,
)

from core.wire.codec import DropReason, WireError
from runtime.files import write_atomic

SIGNERS = "signers.json"  # every robot's public key, beside ca.pem
SIGNATURE_LEN = 64  # bytes of an Ed25519 signature
DOMAIN = b"ringfence relay v1\0"  # what a relay signature is for (never a valid other message)


WORLD = "world"  # the world's name in signers.json (its sightings' attestations)


def sign_key_name(rid: int | None) -> str:
    """The file name of robot ``rid``'s signing key (None: the world's)."""
    return f"{WORLD}.sign.key" if rid is None else f"robot{int(rid)}.sign.key"


class SigningError(ValueError):
    """A key or signers file that cannot be used; ``str(err)`` names the file and why."""


def make_signing_keys(directory: str | os.PathLike, robots: Iterable[int | None], *,
                      signers: str | os.PathLike | None = None) -> dict[int | None, Path]:
    """A fresh Ed25519 key per robot, ``robot<k>.sign.key`` (0600) in ``directory`` (None in
    ``robots``: the world's, ``world.sign.key``), and their public keys added to ``signers``
    (default ``directory/signers.json``; the keys it held already stay, a robot's is
    replaced). Returns ``{robot: key path}``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path = Path(signers) if signers is not None else d / SIGNERS
    public: dict[str, str] = {}
    if path.exists():
        public = {f"robot{r}": k.public_bytes_raw().hex() for r, k in load_signers(path).items()}
        world = load_world_key(path)
        if world is not None:
            public[WORLD] = world.public_bytes_raw().hex()
    out = {}
    for rid in robots:
        key = Ed25519PrivateKey.generate()
        pem = key.private_bytes(ser.Encoding.PEM, ser.PrivateFormat.PKCS8, ser.NoEncryption())
        out[rid] = write_atomic(d / sign_key_name(rid), pem, mode=0o600)
        public[WORLD if rid is None else f"robot{int(rid)}"] = (
            key.public_key().public_bytes_raw().hex())
    write_atomic(path, json.dumps(dict(sorted(public.items())), indent=1).encode())
    return out


def load_signing_key(path: str | os.PathLike) -> Ed25519PrivateKey:
    """A robot's signing key (PEM); raises :class:`SigningError`."""
    try:
        key = ser.load_pem_private_key(Path(path).read_bytes(), password=None)
    except (OSError, ValueError, TypeError) as e:
        raise SigningError(f"{path}: not an unencrypted PEM private key ({e})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise SigningError(f"{path}: not an Ed25519 key ({type(key).__name__})")
    return key


def _read_signers(path: str | os.PathLike) -> dict[str | int, Ed25519PublicKey]:
    """Every key of a signers file: ``WORLD`` or a robot id -> its public key."""
    try:
        raw = json.loads(Path(path).read_bytes())
    except (OSError, ValueError) as e:
        raise SigningError(f"{path}: not a signers file ({e})") from None
    if not isinstance(raw, dict):
        raise SigningError(f"{path}: not a map of robot<k> (or world) to a hex public key")
    out: dict[str | int, Ed25519PublicKey] = {}
    for name, hexkey in raw.items():
        robot = isinstance(name, str) and name.startswith("robot") and name[5:].isdigit()
        if not (robot or name == WORLD):
            raise SigningError(f"{path}: {name!r} is not robot<k> or world")
        try:
            key = Ed25519PublicKey.from_public_bytes(bytes.fromhex(hexkey))
        except (TypeError, ValueError) as e:
            raise SigningError(f"{path}: {name}: not a hex Ed25519 public key ({e})") from None
        out[int(name[5:]) if robot else WORLD] = key
    return out


def load_signers(path: str | os.PathLike) -> dict[int, Ed25519PublicKey]:
    """``{robot: public key}`` from a signers file; raises :class:`SigningError`."""
    return {r: k for r, k in _read_signers(path).items() if isinstance(r, int)}


def load_world_key(path: str | os.PathLike) -> Ed25519PublicKey | None:
    """The world's public key in a signers file (None: it has none); raises
    :class:`SigningError`."""
    return _read_signers(path).get(WORLD)


class RelaySeal:
    """Signs my relays and checks everybody's, for one run (``run_id``: a signature made for
    one run is no good in another, should a user's keys serve several).

    ``key`` my signing key (None: I only check); ``signers`` every robot's public key."""

    def __init__(self, run_id: str, signers: Mapping[int, Ed25519PublicKey],
                 key: Ed25519PrivateKey | None = None) -> None:
        self._prefix = DOMAIN + run_id.encode() + b"\0"
        self._signers = dict(signers)
        self._key = key

    def sign(self, signed: bytes) -> bytes:
        """The signature of the signed part of one of my relays."""
        if self._key is None:
            raise SigningError("this seal has no signing key")
        return self._key.sign(self._prefix + signed)

    def check(self, origin: int, signed: bytes, signature: Any) -> None:
        """Raise :class:`WireError` unless ``signature`` is ``origin``'s over ``signed``:
        ``NO_SIGNATURE`` (none, or not 64 bytes), ``UNKNOWN_SIGNER`` (no key for ``origin``),
        ``BAD_SIGNATURE`` (not its key's, or the bytes changed)."""
        if not isinstance(signature, bytes) or len(signature) != SIGNATURE_LEN:
            raise WireError(DropReason.NO_SIGNATURE, f"relay of robot {origin}")
        key = self._signers.get(origin)
        if key is None:
            raise WireError(DropReason.UNKNOWN_SIGNER, f"no key for robot {origin}")
        try:
            key.verify(signature, self._prefix + signed)
        except InvalidSignature:
            raise WireError(DropReason.BAD_SIGNATURE, f"relay of robot {origin}") from None

    def matches(self, rid: int) -> bool:
        """Whether my signing key is robot ``rid``'s in the signers file."""
        own = self._signers.get(rid)
        return (self._key is not None and own is not None and own.public_bytes_raw()
                == self._key.public_key().public_bytes_raw())


def seal_for(st: Any) -> RelaySeal | None:
    """The relay seal of a robot's settings (``id``, ``run_id``, ``sign_key``, ``signers``,
    ``tls_ca``, ``unsigned``): None in a plain run (no TLS files, no signers) or a bench's
    ``unsigned`` one; with the TLS files both key files are required. Raises
    :class:`~runtime.flags.OptionError` naming the flag."""
    from runtime.flags import OptionError

    if st.unsigned or not (st.tls_ca or st.signers or st.sign_key):
        return None
    for flag, v in (("--signers", st.signers), ("--sign-key", st.sign_key)):
        if not v:
            raise OptionError(flag, "a robot of a run with credentials signs its relays and "
                              "checks everybody's: give --sign-key and --signers (python -m "
                              "runtime.credentials makes them)")
    try:
        signers = load_signers(st.signers)
    except SigningError as e:
        raise OptionError("--signers", str(e)) from None
    try:
        seal = RelaySeal(st.run_id, signers, load_signing_key(st.sign_key))
    except SigningError as e:
        raise OptionError("--sign-key", str(e)) from None
    if not seal.matches(st.id):
        raise OptionError("--sign-key", f"{st.sign_key}: not robot {st.id}'s key in "
                          f"{st.signers}")
    return seal
