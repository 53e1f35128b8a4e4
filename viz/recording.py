"""One process's part of the run's recording.

Every process (world and robots) opens its own :class:`rerun.RecordingStream` with
application id ``ringfence`` and recording id = the run id, so the viewer (and
``rerun rrd merge``) joins them into one recording. Its sinks: a file of its own
(``--rrd``: a SIGKILLed robot loses only its last ~200 ms, nobody else's data) and, when the
run is watched live, the viewer's gRPC proxy (``--rerun-url``). Time is ``sim_time``, the
world's mission clock ``t`` (robots get it in every tick).
"""

from __future__ import annotations

import logging
import socket
from pathlib import Path

import rerun as rr

from viz.viewer import url_address

log = logging.getLogger(__name__)

APP_ID = "ringfence"
TIMELINE = "sim_time"
CONNECT_TIMEOUT = 2.0  # s: a live sink whose server is not there is skipped, not waited for


def reachable(url: str, timeout: float = CONNECT_TIMEOUT) -> bool:
    """Whether something listens at the URL's address (a gRPC sink to nowhere blocks ~5 s)."""
    addr = url_address(url)
    if addr is None:
        return False
    try:
        with socket.create_connection(addr, timeout=timeout):
            return True
    except OSError:
        return False


def open_recording(run_id: str, *, rrd: str | Path | None = None, url: str | None = None,
                   properties: bool = False) -> rr.RecordingStream | None:
    """The process's recording stream with its sinks, or None when neither is given.

    An unreachable ``url`` is reported on stderr and skipped; the file sink still records.
    ``properties``: send the recording's properties (one process does: the world).
    """
    sinks: list[rr.FileSink | rr.GrpcSink] = []
    if rrd is not None:
        Path(rrd).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(rrd)))
    if url is not None:
        if reachable(url):
            sinks.append(rr.GrpcSink(url))
        else:
            log.warning("no Rerun viewer at %s; not streaming live", url)
    if not sinks:
        return None
    rec = rr.RecordingStream(APP_ID, recording_id=run_id, send_properties=properties)
    rec.set_sinks(*sinks)
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    """Flush what is buffered (bounded) and detach the sinks."""
    try:
        rec.flush(timeout_sec=5.0)
    except Exception as err:  # a viewer gone mid-run must not fail the process
        log.warning("flushing the recording: %s", err)
    try:
        rec.disconnect()
    except Exception:
        pass
