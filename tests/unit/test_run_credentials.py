"""Issue 25, run-bound credentials: a certificate names its run and lasts the run, the run's
access control knows only its own, and the keys a killed launcher left are removed at the next
start."""

from __future__ import annotations

import datetime
import json
import os
from pathlib import Path

import pytest

from runtime.acl import access_control
from runtime.credentials import bound_run, make_credentials, remove_dead_keys


def _cert(path: str):  # type: ignore[no-untyped-def]
    from cryptography import x509

    return x509.load_pem_x509_certificate(Path(path).read_bytes())


def test_a_runs_certificates_name_it_and_last_its_wall_limit(tmp_path: Path) -> None:
    ids = make_credentials(tmp_path / "credentials", ["world", "robot1"], run_id="runA",
                           validity=datetime.timedelta(seconds=900), sign=False)
    cert = _cert(ids["robot1"].cert)
    cn = cert.subject.rfc4514_string()
    assert cn == "CN=robot1@runA" and bound_run(ids["robot1"].cert) == "runA"
    life = cert.not_valid_after_utc - cert.not_valid_before_utc
    assert life <= datetime.timedelta(seconds=900 + 300 + 1)  # (+ the backdating)
    acl = access_control("runB", 2)  # another run's access control: robot1@runA is nobody
    names = {n for s in acl["subjects"] for n in s["cert_common_names"]}
    assert "robot1@runA" not in names and "robot1@runB" in names and "robot1" not in names


def test_a_certificate_of_another_run_is_refused_at_start(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from runtime.flags import OptionError
    from runtime.session import security

    ids = make_credentials(tmp_path / "c", ["robot0"], run_id="runA", sign=False)
    i = ids["robot0"]
    st = SimpleNamespace(run_id="runB", tls_ca=i.ca, tls_cert=i.cert, tls_key=i.key,
                         listen=["tls/127.0.0.1:0"], connect=[], zenoh_mode="peer")
    assert security(SimpleNamespace(**{**vars(st), "run_id": "runA"}), 1)["acl"]["enabled"]
    with pytest.raises(OptionError, match="runA"):
        security(st, 1)


def test_the_keys_of_runs_that_are_over_are_removed_at_the_next_start(tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    for run, pids in (("dead", {"world": 2**22 + 12345, "robots": {}}),
                      ("live", {"world": os.getpid(), "robots": {}}), ("mine", None)):
        make_credentials(runs / run / "credentials", ["robot0"], run_id=run, sign=False)
        if pids is not None:
            (runs / run / "pids.json").write_text(json.dumps(pids))
    gone = remove_dead_keys(runs, keep=runs / "mine")
    assert [p.parent.parent.name for p in gone] == ["dead"]
    assert list((runs / "live" / "credentials").glob("*.key"))
    assert list((runs / "mine" / "credentials").glob("*.key"))
    assert list((runs / "dead" / "credentials").glob("*.pem"))  # (certificates are public)
