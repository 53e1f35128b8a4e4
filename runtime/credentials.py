"""A run's credentials: one X.509 certificate per process, signed by the run's CA.

The launcher makes them before it starts anyone (:func:`make_credentials`): a fresh CA per run
(its private key lives only in the launcher's memory and is never written, so nobody can mint
another identity for this run afterwards), or the CA a multi-host user supplies
(``--tls-ca-cert``/``--tls-ca-key``: then certificates made elsewhere with the same CA, e.g.
by ``python -m runtime.credentials --run-id``, join the same run). Each process gets a
certificate with common name ``world@<run id>`` or ``robot<k>@<run id>`` (:func:`cert_name`),
the name Zenoh's access control knows it by (:mod:`runtime.acl`): a key of another run is no
identity in this one. The launcher's are valid the run's wall limit and a little more.
Private keys are written mode 0600 in a 0700 directory; :func:`remove_private_keys` deletes
them when the run ends (the certificates stay: public), and :func:`remove_dead_keys` those a
killed launcher left, at the next start.
"""

from __future__ import annotations

import argparse
import datetime
import ipaddress
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from runtime.files import write_atomic
from runtime.pids import pid_alive

CA_NAME = "ringfence run CA"
VALIDITY = datetime.timedelta(days=7)  # a run's certificates (a run lasts minutes)
BACKDATE = datetime.timedelta(minutes=5)  # clocks of a few hosts a little apart
LOCAL_NAMES = ("localhost", "127.0.0.1", "::1")  # also in every certificate's names


def process_name(rid: int | None) -> str:
    """The identity of a process: ``world`` (``rid`` None) or ``robot<rid>``."""
    return "world" if rid is None else f"robot{int(rid)}"


RUN_SEP = "@"  # a run-bound certificate's common name: ``<name>@<run id>``


def cert_name(name: str, run_id: str | None) -> str:
    """The common name of ``name``'s certificate: bound to run ``run_id`` (None: any run, a
    CA of one's own for hand-made certificates without ``--run-id``)."""
    return name if run_id is None else f"{name}{RUN_SEP}{run_id}"


def bound_run(cert_path: str) -> str | None:
    """The run a certificate is bound to (its common name's ``@<run id>``; None: unbound or
    unreadable)."""
    from cryptography import x509
    from cryptography.x509.oid import NameOID

    try:
        with open(cert_path, "rb") as f:
            cert = x509.load_pem_x509_certificate(f.read(1 << 16))
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
    except (OSError, ValueError, IndexError):
        return None
    return str(cn).split(RUN_SEP, 1)[1] if RUN_SEP in str(cn) else None


@dataclass(frozen=True)
class Identity:
    """The TLS files of one process: the CA it trusts, its certificate and its private key;
    a robot's also its relay signing key and every robot's public keys, the world's its
    sightings' signing key (:mod:`runtime.signing`, :mod:`runtime.attestation`; None: not
    made)."""

    ca: str
    cert: str
    key: str
    sign_key: str | None = None
    signers: str | None = None


def robot_of(name: str) -> int | None:
    """The robot id of identity ``name`` (``robot<k>``), None for another."""
    return int(name[5:]) if name.startswith("robot") and name[5:].isdigit() else None


def _name(cn: str) -> Any:
    from cryptography.x509 import Name, NameAttribute
    from cryptography.x509.oid import NameOID

    return Name([NameAttribute(NameOID.COMMON_NAME, cn)])


def _alt_names(hosts: Iterable[str]) -> Any:
    from cryptography import x509

    out: list[Any] = []
    for h in dict.fromkeys(hosts):
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(out)


def _pem(cert: Any) -> bytes:
    from cryptography.hazmat.primitives.serialization import Encoding

    return bytes(cert.public_bytes(Encoding.PEM))


def _key_pem(key: Any) -> bytes:
    from cryptography.hazmat.primitives import serialization as s

    return bytes(key.private_bytes(s.Encoding.PEM, s.PrivateFormat.PKCS8, s.NoEncryption()))


def new_ca() -> tuple[Any, Any]:
    """``(certificate, private key)`` of a fresh self-signed CA (ECDSA P-256)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec

    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(_name(CA_NAME)).issuer_name(_name(CA_NAME))
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - BACKDATE).not_valid_after(now + VALIDITY)
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(
                digital_signature=True, key_cert_sign=True, crl_sign=True,
                content_commitment=False, key_encipherment=False, data_encipherment=False,
                key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
            .sign(key, hashes.SHA256()))
    return cert, key


class CAError(ValueError):
    """A CA that cannot be used: ``part`` is ``"cert"`` or ``"key"``, ``str(err)`` says why."""

    def __init__(self, part: str, text: str) -> None:
        super().__init__(text)
        self.part = part


def load_ca(cert_path: str, key_path: str) -> tuple[Any, Any]:
    """A user's CA from PEM files; :class:`CAError` naming the file and why."""
    from cryptography import x509
    from cryptography.hazmat.primitives.serialization import load_pem_private_key

    try:
        cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    except (OSError, ValueError) as e:
        raise CAError("cert", f"{cert_path}: not a PEM certificate ({e})") from None
    try:
        key = load_pem_private_key(Path(key_path).read_bytes(), password=None)
    except (OSError, ValueError, TypeError) as e:
        raise CAError("key", f"{key_path}: not an unencrypted PEM private key ({e})") from None
    if key.public_key().public_numbers() != cert.public_key().public_numbers():  # type: ignore[union-attr]
        raise CAError("key", f"{key_path}: not the private key of {cert_path}")
    return cert, key


def issue(ca: tuple[Any, Any], cn: str, hosts: Iterable[str] = (), *,
          validity: datetime.timedelta = VALIDITY, alt: str | None = None) -> tuple[bytes, bytes]:
    """``(certificate PEM, private key PEM)`` of ``cn``, signed by ``ca``, valid ``validity``
    from now; for TLS server and client use, with ``alt`` (default ``cn``), ``hosts`` (and
    :data:`LOCAL_NAMES`) as its names."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID

    ca_cert, ca_key = ca
    key = ec.generate_private_key(ec.SECP256R1())
    now = datetime.datetime.now(datetime.UTC)
    cert = (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - BACKDATE).not_valid_after(now + validity)
            .add_extension(_alt_names([alt or cn, *hosts, *LOCAL_NAMES]), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]),
                           critical=False)
            .sign(ca_key, hashes.SHA256()))
    return _pem(cert), _key_pem(key)


def make_credentials(directory: str | os.PathLike, names: Sequence[str], *,
                     ca: tuple[Any, Any] | None = None, hosts: Iterable[str] = (),
                     sign: bool = True, signers: str | os.PathLike | None = None,
                     run_id: str | None = None,
                     validity: datetime.timedelta = VALIDITY) -> dict[str, Identity]:
    """Write ``ca.pem`` and ``<name>.pem``/``<name>.key`` for every name into ``directory``
    (made 0700; keys 0600); ``ca`` None: a fresh CA whose key is never written. With ``sign``,
    every ``robot<k>`` also gets its relay signing key ``robot<k>.sign.key`` (0600), the world
    ``world.sign.key`` (its attestations of sightings), and their public keys go into
    ``signers`` (default ``directory/signers.json``, keys already there
    kept; :func:`runtime.signing.make_signing_keys`). ``run_id``: the certificates name it
    (:func:`cert_name`; the run's access control knows them only so), valid ``validity``."""
    from runtime.signing import SIGNERS, make_signing_keys

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    ca = ca or new_ca()
    ca_path = write_atomic(d / "ca.pem", _pem(ca[0]))
    hosts = list(hosts)
    signing = [robot_of(n) for n in names if n == "world" or robot_of(n) is not None]
    signers_path = Path(signers) if signers is not None else d / SIGNERS
    sign_keys = make_signing_keys(d, signing, signers=signers_path) if sign and signing else {}
    out = {}
    for name in names:
        cert, key = issue(ca, cert_name(name, run_id), hosts, validity=validity, alt=name)
        rid = robot_of(name)
        signed = rid in sign_keys
        out[name] = Identity(ca=str(ca_path), cert=str(write_atomic(d / f"{name}.pem", cert)),
                             key=str(write_atomic(d / f"{name}.key", key, mode=0o600)),
                             sign_key=str(sign_keys[rid]) if signed else None,
                             signers=str(signers_path) if signed and rid is not None else None)
    return out


def per_process_dirs(directory: str | os.PathLike, robots: int, *,
                     ca: tuple[Any, Any] | None = None, owner: int | None = None) -> None:
    """``directory/<name>/`` for the world and every robot, each with only its own key (one
    directory to mount in each container, :func:`mounted_flags`), from one CA (None: a fresh
    one whose key is not kept); chowned to uid and gid ``owner`` when this process may."""
    from runtime.signing import SIGNERS

    ca = ca or new_ca()
    names = [process_name(None), *(process_name(r) for r in range(robots))]
    everyone = Path(directory) / SIGNERS  # every robot's public key, then copied to each
    for name in names:
        make_credentials(Path(directory) / name, [name], ca=ca, signers=everyone)
    for name in names:
        sub = Path(directory) / name
        write_atomic(sub / SIGNERS, everyone.read_bytes())
        if owner is not None and os.geteuid() == 0:
            for p in [sub, *sub.iterdir()]:
                os.chown(p, owner, owner)


def mounted_flags(name: str, at: str = "/tls") -> list[str]:
    """The TLS flags of process ``name`` with its directory of :func:`per_process_dirs`
    mounted at ``at`` (a robot's with its signing key and the signers)."""
    from runtime.signing import SIGNERS, sign_key_name

    flags = ["--tls-ca", f"{at}/ca.pem", "--tls-cert", f"{at}/{name}.pem",
             "--tls-key", f"{at}/{name}.key"]
    rid = robot_of(name)
    if rid is not None:
        flags += ["--sign-key", f"{at}/{sign_key_name(rid)}", "--signers", f"{at}/{SIGNERS}"]
    elif name == process_name(None):
        flags += ["--sign-key", f"{at}/{sign_key_name(None)}"]
    return flags


def remove_dead_keys(runs: str | os.PathLike, keep: str | os.PathLike | None = None,
                     young: float = 600.0) -> list[Path]:
    """Delete the private keys left in ``runs/<run>/credentials`` by runs that are over (a
    launcher killed before it removed them): a run none of whose processes
    (``pids.json``) is alive, or without ``pids.json`` and older than ``young`` s (one just
    starting has none yet). ``keep``: the run directory of this run. Returns the keys
    removed."""
    import json
    import time

    out: list[Path] = []
    for cred in Path(runs).glob("*/credentials"):
        run = cred.parent
        if keep is not None and run.resolve() == Path(keep).resolve():
            continue
        keys = list(cred.glob("*.key"))
        if not keys:
            continue
        try:
            pids = json.loads((run / "pids.json").read_text())
            alive = [p for p in [pids.get("world"), *(pids.get("robots") or {}).values()]
                     if isinstance(p, int) and pid_alive(p)]
        except (OSError, ValueError, AttributeError):
            try:
                alive = [0] if time.time() - cred.stat().st_mtime < young else []
            except OSError:
                continue
        if not alive:
            for k in keys:
                k.unlink(missing_ok=True)
                out.append(k)
    return out
    return True


def remove_private_keys(directory: str | os.PathLike) -> None:
    """Delete the ``*.key`` files of a run's credentials (the run is over): the TLS keys and
    the robots' and the world's signing keys (``robot<k>.sign.key``, ``world.sign.key``)."""
    for p in Path(directory).glob("*.key"):
        p.unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m runtime.credentials DIR --name robot3 ...``: certificates for processes of a
    run started by hand (another host, containers), signed by a CA of one's own; each robot
    also gets its relay signing key, and its public key goes into ``DIR/signers.json`` (or
    ``--signers FILE``: give every robot of the run the same file)."""
    p = argparse.ArgumentParser(prog="python -m runtime.credentials", description=main.__doc__)
    p.add_argument("dir", help="where to write ca.pem, <name>.pem and <name>.key")
    p.add_argument("--name", action="append", required=True,
                   help="a process identity: world or robot<k> (repeatable)")
    p.add_argument("--host", action="append", default=[],
                   help="a DNS name or address to put in every certificate (repeatable)")
    p.add_argument("--ca-cert", help="the CA certificate (PEM); with --ca-key")
    p.add_argument("--ca-key", help="the CA private key (PEM, unencrypted)")
    p.add_argument("--signers", help="add the robots' public keys to this file (default "
                   "DIR/signers.json); every robot of a run needs all of them")
    p.add_argument("--run-id", help="bind the certificates to this run (its access control "
                   "then takes them, and no other run's does)")
    a = p.parse_args(argv)
    try:
        if bool(a.ca_cert) != bool(a.ca_key):
            raise ValueError("--ca-cert and --ca-key go together")
        for n in a.name:
            if n != "world" and robot_of(n) is None:
                raise ValueError(f"--name: {n!r} is not world or robot<k>")
        ca = load_ca(a.ca_cert, a.ca_key) if a.ca_cert else None
        if ca is None:  # a CA of its own for this set, kept so that more can be signed later
            ca = new_ca()
            write_atomic(Path(a.dir) / "ca.key", _key_pem(ca[1]), mode=0o600)
        make_credentials(a.dir, a.name, ca=ca, hosts=a.host, signers=a.signers,
                         run_id=a.run_id)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
