"""MessagePack wire format of the ring: one envelope, strict validation, counted drops.

Envelope (a msgpack map with exactly these keys)::

    {"v": WIRE_VERSION, "k": kind, "s": sender, "n": seq, "b": body}

``kind`` is a non-empty str (<= 64 chars), ``sender`` an int, ``seq`` a non-negative int and
``body`` a map with str keys. Floats anywhere in the body must be finite: the wire never carries
NaN or infinities (``encode`` refuses them, ``decode`` drops them).

Numpy float arrays travel as a msgpack extension (type ``EXT_F64``): one byte ``ndim``, ``ndim``
little-endian uint32 dims, then the raw little-endian float64 data. ``encode`` converts any
``np.ndarray`` in the body; ``decode`` gives it back as a float64 ``np.ndarray``.

The envelope is read first with its body left raw (:func:`open_envelope`): :func:`decode` then
reads the body as plain msgpack, a typed reader (:func:`core.wire.messages.decode`) as its
message struct. Bad input never raises past :func:`try_decode`: it is dropped and counted by
reason in a :class:`DropCounter`.
"""

from __future__ import annotations

import math
import struct
import threading
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum
from itertools import repeat
from typing import Annotated, Any

import msgspec
import numpy as np

WIRE_VERSION = 1
DEFAULT_MAX_BYTES = 64 * 1024
EXT_F64 = 1
MAX_COUNT = 2**53  # every count on the wire (ids, epochs, seqs, ticks): exact in a float64
MAX_KIND_LEN = 64
MAX_DEPTH = 16
MAX_NDIM = 8


class DropReason(StrEnum):
    """Why an incoming payload was dropped."""

    NOT_BYTES = "not_bytes"
    TOO_LARGE = "too_large"
    MALFORMED = "malformed"  # not (exactly one) msgpack object
    NOT_ENVELOPE = "not_envelope"  # not a map with exactly the envelope keys
    BAD_VERSION = "bad_version"
    BAD_FIELD = "bad_field"  # an envelope field or body value of the wrong type
    NONFINITE = "nonfinite"
    BAD_ARRAY = "bad_array"
    UNKNOWN_KIND = "unknown_kind"
    WRONG_SENDER = "wrong_sender"  # sender does not match the key it came on
    BAD_BODY = "bad_body"  # kind-specific body validation failed
    QUEUE_FULL = "queue_full"  # receiver overloaded, sample not queued
    RATE_LIMITED = "rate_limited"  # the sender is over its rate (agent/inbox.py), not queued
    NO_SIGNATURE = "no_signature"  # a relay without its origin's signature
    UNKNOWN_SIGNER = "unknown_signer"  # a relay of an origin with no public key
    BAD_SIGNATURE = "bad_signature"  # a relay whose signature is not its origin's over it
    BAD_ATTESTATION = "bad_attestation"  # an O_new without the world's attestation of each
    PLAN_BOUNDS = "plan_bounds"  # a plan longer, with more segments, or not ending at rest
    NOT_AUTHOR = "not_author"  # a plan relayed (or reported) under another robot's id
    CPU_BUDGET = "cpu_budget"  # an origin whose relays cost more CPU than its budget


class WireError(ValueError):
    """A payload or field failed validation; ``reason`` says why."""

    def __init__(self, reason: DropReason, detail: str = "") -> None:
        super().__init__(f"{reason.value}: {detail}" if detail else reason.value)
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True, slots=True)
class Message:
    """A decoded, validated envelope."""

    kind: str
    sender: int
    seq: int
    body: Any  # a dict (:func:`decode`) or the kind's message struct (a typed reader)


class DropCounter:
    """Thread-safe count of dropped payloads per :class:`DropReason`."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()

    def add(self, reason: DropReason | str, n: int = 1) -> None:
        """Count ``n`` drops for ``reason``."""
        with self._lock:
            self._counts[str(reason)] += n

    def __getitem__(self, reason: DropReason | str) -> int:
        with self._lock:
            return self._counts[str(reason)]

    @property
    def total(self) -> int:
        """All drops so far."""
        with self._lock:
            return sum(self._counts.values())

    def as_dict(self) -> dict[str, int]:
        """A snapshot ``{reason: count}`` (only reasons seen)."""
        with self._lock:
            return dict(self._counts)


# ---------------------------------------------------------------------------------------------
# arrays


def pack_array(a: np.ndarray) -> msgspec.msgpack.Ext:
    """The compact wire form of a real array: ``EXT_F64`` with shape header + LE float64 data."""
    arr = np.asarray(a)
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"only real numeric arrays go on the wire, got dtype {arr.dtype}")
    if arr.ndim > MAX_NDIM:
        raise ValueError(f"array has {arr.ndim} dims, max {MAX_NDIM}")
    arr = np.ascontiguousarray(arr, dtype="<f8")
    if not np.isfinite(arr).all():
        raise ValueError("array holds non-finite values")
    head = struct.pack(f"<B{arr.ndim}I", arr.ndim, *arr.shape)
    return msgspec.msgpack.Ext(EXT_F64, head + arr.tobytes())


def unpack_array(data: bytes | memoryview) -> np.ndarray:
    """Inverse of :func:`pack_array`'s payload; raises :class:`WireError` (``BAD_ARRAY``)."""
    if len(data) < 1:
        raise WireError(DropReason.BAD_ARRAY, "empty array header")
    ndim = data[0]
    head = 1 + 4 * ndim
    if ndim > MAX_NDIM or len(data) < head:
        raise WireError(DropReason.BAD_ARRAY, "bad array header")
    shape = struct.unpack_from(f"<{ndim}I", data, 1)
    count = math.prod(shape)
    if len(data) - head != 8 * count:
        raise WireError(DropReason.BAD_ARRAY, "array size does not match its shape")
    arr = np.frombuffer(data, dtype="<f8", count=count, offset=head).reshape(shape)
    if not np.isfinite(arr).all():
        raise WireError(DropReason.NONFINITE, "array holds non-finite values")
    return arr.astype(np.float64, copy=True)


def ext_hook(code: int, data: memoryview) -> Any:
    """Decoders' hook for msgpack extensions: ``EXT_F64`` arrays, nothing else."""
    if code != EXT_F64:
        raise WireError(DropReason.BAD_ARRAY, f"unknown ext type {code}")
    return unpack_array(data)


def encode_default(obj: Any) -> Any:
    """The encoder's fallback for numpy values."""
    if isinstance(obj, np.ndarray):
        return pack_array(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    raise TypeError(f"cannot put {type(obj).__name__} on the wire")


# ---------------------------------------------------------------------------------------------
# validation helpers


# leaves that need no check (exact types: the fast path of the per-message walk)
_PLAIN = frozenset({int, str, bytes, bool, type(None)})


def _check_tree(obj: Any, depth: int = 0) -> None:
    """Raise WireError if ``obj`` holds a non-finite float, a non-str map key, or nests too deep."""
    if depth > MAX_DEPTH:
        raise WireError(DropReason.BAD_FIELD, "nesting too deep")
    leaf = depth < MAX_DEPTH  # a leaf one level down is fine (checked here, not recursed)
    plain = _PLAIN if leaf else frozenset()
    _isfinite = math.isfinite
    if isinstance(obj, float):
        if not _isfinite(obj):
            raise WireError(DropReason.NONFINITE, "non-finite float")
    elif isinstance(obj, dict | list | tuple):
        is_map = isinstance(obj, dict)
        for k, v in (obj.items() if is_map else zip(repeat(None), obj)):
            if is_map and type(k) is not str and not isinstance(k, str):
                raise WireError(DropReason.BAD_FIELD, "map key is not a str")
            tv = type(v)
            if tv in plain:
                continue
            if tv is float and leaf:
                if not _isfinite(v):
                    raise WireError(DropReason.NONFINITE, "non-finite float")
                continue
            _check_tree(v, depth + 1)
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and not np.isfinite(obj).all():
            raise WireError(DropReason.NONFINITE, "array holds non-finite values")


def is_int(x: Any) -> bool:
    """True for a Python int that is not a bool."""
    return isinstance(x, int) and not isinstance(x, bool)


def int_field(x: Any, *, lo: int | None = None, hi: int | None = None, name: str = "value") -> int:
    """``x`` as an int within ``[lo, hi]``; raises WireError(BAD_FIELD)."""
    if not is_int(x):
        raise WireError(DropReason.BAD_FIELD, f"{name} is not an int")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise WireError(DropReason.BAD_FIELD, f"{name}={x} out of range")
    return x


def finite_float(x: Any, *, name: str = "value") -> float:
    """``x`` (int or float, not bool) as a finite float; raises WireError."""
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise WireError(DropReason.BAD_FIELD, f"{name} is not a number")
    f = float(x)
    if not math.isfinite(f):
        raise WireError(DropReason.NONFINITE, f"{name} is not finite")
    return f


def str_field(x: Any, *, max_len: int = 256, name: str = "value") -> str:
    """``x`` as a non-empty str of at most ``max_len`` chars; raises WireError(BAD_FIELD)."""
    if not isinstance(x, str) or not x or len(x) > max_len:
        raise WireError(DropReason.BAD_FIELD, f"{name} is not a short non-empty str")
    return x


def require(body: Mapping[str, Any], key: str) -> Any:
    """``body[key]``; raises WireError(BAD_BODY) when missing."""
    try:
        return body[key]
    except (KeyError, TypeError):
        raise WireError(DropReason.BAD_BODY, f"missing field {key!r}") from None


def float_array(obj: Any, shape: Sequence[int | None], *, name: str = "array") -> np.ndarray:
    """Validate ``obj`` as a finite float64 array of ``shape`` (``None`` = any length).

    Accepts an ``np.ndarray`` (as decoded from the ``EXT_F64`` extension), a (nested) list or
    tuple of numbers, or raw little-endian float64 ``bytes`` (reshaped to ``shape``; at most one
    ``None`` dim then). Returns a new float64 array; raises WireError(BAD_ARRAY / NONFINITE).
    """
    want = tuple(shape)
    if type(obj) is list and len(want) == 1 and (want[0] is None or want[0] == len(obj)) \
            and all(type(x) is float or type(x) is int for x in obj):
        # fast path: a flat list of plain numbers (no bools: their type is bool)
        if not all(map(math.isfinite, obj)):
            raise WireError(DropReason.NONFINITE, f"{name}: non-finite values")
        return np.array(obj, dtype=np.float64)
    if isinstance(obj, bytes | bytearray | memoryview):
        raw = bytes(obj)
        if len(raw) % 8:
            raise WireError(DropReason.BAD_ARRAY, f"{name}: byte length not a multiple of 8")
        if sum(d is None for d in want) > 1:
            raise WireError(DropReason.BAD_ARRAY, f"{name}: raw bytes need <= 1 free dim")
        flat = np.frombuffer(raw, dtype="<f8")
        known = math.prod(d for d in want if d is not None)
        free = None in want
        if known == 0 or flat.size % known or (not free and flat.size != known):
            raise WireError(DropReason.BAD_ARRAY, f"{name}: {flat.size} values for {want}")
        dims = tuple(flat.size // known if d is None else d for d in want)
        arr = flat.reshape(dims).astype(np.float64)
    elif isinstance(obj, np.ndarray | list | tuple):
        try:
            arr = np.array(obj, dtype=np.float64)
        except (TypeError, ValueError):
            raise WireError(DropReason.BAD_ARRAY, f"{name}: not a numeric array") from None
        if isinstance(obj, list | tuple) and _has_bool(obj):
            raise WireError(DropReason.BAD_ARRAY, f"{name}: holds bools")
    else:
        raise WireError(DropReason.BAD_ARRAY, f"{name}: {type(obj).__name__} is not an array")
    if arr.ndim != len(want) or any(
        d is not None and d != n for d, n in zip(want, arr.shape, strict=True)
    ):
        raise WireError(DropReason.BAD_ARRAY, f"{name}: shape {arr.shape}, want {want}")
    if not np.isfinite(arr).all():
        raise WireError(DropReason.NONFINITE, f"{name}: non-finite values")
    return arr


def _has_bool(obj: Any) -> bool:
    if isinstance(obj, bool):
        return True
    if isinstance(obj, list | tuple):
        return any(_has_bool(v) for v in obj)
    return False


# ---------------------------------------------------------------------------------------------
# envelope


class _Envelope(msgspec.Struct, forbid_unknown_fields=True):
    """The envelope as read: its fields checked by :func:`open_envelope`, the body left raw."""

    v: Any
    k: Any
    s: Any
    n: Any
    b: msgspec.Raw


class _Checked(msgspec.Struct, forbid_unknown_fields=True):
    """The envelope of a well-formed payload, its header checked by msgspec itself (the fast
    way; a payload it refuses is looked at again as an :class:`_Envelope` for the reason)."""

    v: int
    k: Annotated[str, msgspec.Meta(min_length=1, max_length=MAX_KIND_LEN)]
    s: int
    n: Annotated[int, msgspec.Meta(ge=0, le=MAX_COUNT)]
    b: msgspec.Raw


_ENCODER = msgspec.msgpack.Encoder(enc_hook=encode_default)
_ENVELOPE = msgspec.msgpack.Decoder(_Envelope, ext_hook=ext_hook)
_CHECKED = msgspec.msgpack.Decoder(_Checked, ext_hook=ext_hook)
_ENVELOPE_KEYS = frozenset(_Envelope.__struct_fields__)
_ANY = msgspec.msgpack.Decoder(ext_hook=ext_hook)  # (a plain body: maps, lists, arrays)


class _Packed(msgspec.Struct):
    """An envelope to write, its body already packed (the same bytes as :func:`encode`'s)."""

    v: int
    k: str
    s: int
    n: int
    b: msgspec.Raw


def encode_body(body: Mapping[str, Any]) -> bytes:
    """The bytes of one envelope's body. Raises ValueError/TypeError on a body ``decode`` would
    drop."""
    if not isinstance(body, Mapping):
        raise TypeError("body must be a mapping")
    body = dict(body)
    _check_tree(body)
    return _ENCODER.encode(body)


def pack(kind: str, body: bytes, *, sender: int, seq: int) -> bytes:
    """One envelope around a body already packed (:func:`encode_body`, or a typed header's
    bytes): the bytes :func:`encode` makes of the same body."""
    str_field(kind, max_len=MAX_KIND_LEN, name="kind")
    int_field(sender, name="sender")
    int_field(seq, lo=0, hi=MAX_COUNT, name="seq")
    return _ENCODER.encode(_Packed(WIRE_VERSION, kind, sender, seq, msgspec.Raw(body)))


def encode(kind: str, body: Mapping[str, Any], *, sender: int, seq: int) -> bytes:
    """Pack one envelope. Raises ValueError/TypeError on input that ``decode`` would drop."""
    return pack(kind, encode_body(body), sender=sender, seq=seq)


def _malformed(exc: Exception) -> WireError:
    return WireError(DropReason.MALFORMED, f"{type(exc).__name__}: {exc}")


def _sized(payload: Any, max_bytes: int) -> None:
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise WireError(DropReason.NOT_BYTES, type(payload).__name__)
    if len(payload) > max_bytes:
        raise WireError(DropReason.TOO_LARGE, f"{len(payload)} > {max_bytes} bytes")


def _header(v: Any, k: Any, s: Any, n: Any) -> tuple[str, int, int]:
    if not is_int(v) or v != WIRE_VERSION:
        raise WireError(DropReason.BAD_VERSION, repr(v))
    return (str_field(k, max_len=MAX_KIND_LEN, name="kind"), int_field(s, name="sender"),
            int_field(n, lo=0, hi=MAX_COUNT, name="seq"))


def open_envelope(payload: Any, *,
                  max_bytes: int = DEFAULT_MAX_BYTES) -> tuple[str, int, int, msgspec.Raw]:
    """``(kind, sender, seq, raw body)`` of one envelope, for a typed reader of the body;
    raises :class:`WireError` like :func:`decode`."""
    _sized(payload, max_bytes)
    try:
        ok = _CHECKED.decode(payload)
    except (msgspec.ValidationError, msgspec.DecodeError, RecursionError):
        pass  # (why: below)
    else:
        if ok.v == WIRE_VERSION:
            return ok.k, ok.s, ok.n, ok.b
    try:
        env = _ENVELOPE.decode(payload)
    except msgspec.ValidationError as exc:  # not a map, or not exactly the envelope keys
        raise WireError(DropReason.NOT_ENVELOPE, str(exc)) from None
    except (msgspec.DecodeError, RecursionError) as exc:
        raise _malformed(exc) from None
    return (*_header(env.v, env.k, env.s, env.n), env.b)


def decode(payload: Any, *, max_bytes: int = DEFAULT_MAX_BYTES) -> Message:
    """Parse and validate one envelope, its body as a plain dict; raises :class:`WireError`."""
    _sized(payload, max_bytes)
    try:
        env = _ANY.decode(payload)
    except (msgspec.DecodeError, RecursionError, TypeError) as exc:  # (TypeError: unhashable key)
        raise _malformed(exc) from None
    if not isinstance(env, dict) or env.keys() != _ENVELOPE_KEYS:
        raise WireError(DropReason.NOT_ENVELOPE)
    kind, sender, seq = _header(env["v"], env["k"], env["s"], env["n"])
    body = env["b"]
    if not isinstance(body, dict):
        raise WireError(DropReason.BAD_FIELD, "body is not a map")
    _check_tree(body)
    return Message(kind=kind, sender=sender, seq=seq, body=body)


def try_decode(
    payload: Any, *, max_bytes: int = DEFAULT_MAX_BYTES, drops: DropCounter | None = None
) -> Message | None:
    """:func:`decode`, but a bad payload returns None and is counted in ``drops``."""
    try:
        return decode(payload, max_bytes=max_bytes)
    except WireError as err:
        if drops is not None:
            drops.add(err.reason)
        return None
