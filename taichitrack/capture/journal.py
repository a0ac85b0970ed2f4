"""The recording journal: an append-only file that a crash cannot corrupt.

``record`` never writes the session file while the person performs. It appends what it
captures to ``SESSION.h5.journal`` and syncs it to disk at least every half second; when
the recording ends, :func:`replay` turns the journal into the session file (written
atomically by SessionWriter) and the journal is deleted. After a crash, a kill or a power
cut, the journal holds everything up to its last sync and ``taichitrack repair`` replays it.

Layout (little-endian): the magic ``TTJOURNAL1\\n``, then records back to back. A record is
a 17-byte head (kind u8, payload length u32, t_s f64, CRC-32 of the payload u32) and its
payload. ``t_s`` is the host's monotonic clock in seconds. The first record is the
header (JSON). A damaged record is left out and reading goes on at the next intact one; a
torn last record (a crash mid-write) ends the journal.
"""

from __future__ import annotations

import fcntl
import json
import mmap
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from ..atomic import sync_folder
from ..errors import InputError, OutputError

MAGIC = b"TTJOURNAL1\n"
SUFFIX = ".journal"
_HEAD = struct.Struct("<BIdI")

HEADER, BACKGROUND, VIDEO, SERIAL, EVENT = 1, 2, 3, 4, 5
KINDS = (HEADER, BACKGROUND, VIDEO, SERIAL, EVENT)
#: the longest payload a record may claim (a 1920x1080 PNG is about 6 MB)
MAX_PAYLOAD = 64 * 1024 * 1024


def journal_path(session_path) -> Path:
    """The journal of a session being recorded: ``SESSION.h5`` -> ``SESSION.h5.journal``."""
    p = Path(session_path)
    return p.with_name(p.name + SUFFIX)


class JournalWriter:
    """Append records to a new journal file.

    Args:
        path: the journal to create; an existing file is refused (it may hold a recording).
        header: JSON-serialisable dict, the first record (camera, subject, settings).
        sync_every_s: :meth:`maybe_sync` syncs when the oldest unsynced record is this old.
    """

    def __init__(self, path, header: dict, sync_every_s: float = 0.5):
        self.path = Path(path)
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            raise OutputError(self.path, "already exists (an unfinished recording?): run "
                              "'taichitrack repair' on it or move it away") from None
        except OSError as exc:
            raise OutputError(self.path, exc.strerror or str(exc)) from None
        # held until closed: ``repair`` refuses a journal that is still being recorded
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        self._fh = os.fdopen(fd, "wb", buffering=1024 * 1024)
        self.sync_every_s = sync_every_s
        self._dirty_since: float | None = None
        self._fh.write(MAGIC)
        self.append(HEADER, json.dumps(header).encode(), 0.0)
        self.sync()
        sync_folder(self.path.parent)

    def append(self, kind: int, payload: bytes, t_s: float) -> None:
        """Append one record: ``kind`` (one of KINDS), ``payload`` bytes, ``t_s`` host
        monotonic seconds."""
        if kind not in KINDS:
            raise ValueError(f"Expected a record kind in {KINDS}, got {kind!r}")
        payload = bytes(payload)
        self._fh.write(_HEAD.pack(kind, len(payload), float(t_s), zlib.crc32(payload))
                       + payload)
        if self._dirty_since is None:
            self._dirty_since = time.monotonic()

    def maybe_sync(self) -> None:
        """Sync when the oldest record not yet on disk is sync_every_s old (call often)."""
        if (self._dirty_since is not None
                and time.monotonic() - self._dirty_since >= self.sync_every_s):
            self.sync()

    def event(self, name: str, t_s: float, **info) -> None:
        """Append an EVENT record: {"event": name, **info} as JSON."""
        self.append(EVENT, json.dumps({"event": name, **info}).encode(), t_s)

    def sync(self) -> None:
        """Write everything appended so far through to the disk."""
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._dirty_since = None

    def close(self) -> None:
        if not self._fh.closed:
            self.sync()
            self._fh.close()


@dataclass
class JournalContents:
    """What a journal holds, in the order appended. header: the header dict;
    background, video: lists of (t_s, offset, length) of the encoded images in the file
    (read one at a time with :meth:`frame`: a long recording is never loaded whole);
    serial: list of (t_s, bytes) as read off the port; events: list of (t_s, dict);
    skipped: bytes of damaged records between intact ones (left out); torn: bytes after
    the last intact record (a crash mid-write), 0 for a journal closed cleanly. Close it
    (or use ``with``) when done."""

    header: dict
    background: list = field(default_factory=list)
    video: list = field(default_factory=list)
    serial: list = field(default_factory=list)
    events: list = field(default_factory=list)
    skipped: int = 0
    torn: int = 0
    _data: object = None

    def frame(self, entry) -> bytes:
        """The encoded image of a ``background`` or ``video`` entry."""
        _, offset, n = entry
        return self._data[offset:offset + n]

    def close(self) -> None:
        if self._data is not None:
            self._data.close()
            self._data = None

    def __enter__(self) -> JournalContents:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_journal(path) -> JournalContents:
    """Index every intact record of a journal, skipping damaged ones. Raises InputError
    for a journal that a recorder is still writing, or whose header is damaged."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            _check_not_recording(path, fh.fileno())
            size = os.fstat(fh.fileno()).st_size
            data = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
    except FileNotFoundError:
        raise InputError(path, "does not exist") from None
    except IsADirectoryError:
        raise InputError(path, "is a folder, not a recording journal") from None
    try:
        contents = _index(path, data)
    except BaseException:
        if size:
            data.close()
        raise
    contents._data = data if size else None
    return contents


def _check_not_recording(path: Path, fd: int) -> None:
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        raise InputError(path, "is being recorded right now (a recorder holds it); wait for "
                         "it to finish") from None
    fcntl.flock(fd, fcntl.LOCK_UN)


def _record_at(data, pos: int):
    """(kind, n, t_s, payload) of the intact record at ``pos``, or None."""
    if pos + _HEAD.size > len(data):
        return None
    kind, n, t_s, crc = _HEAD.unpack_from(data, pos)
    start = pos + _HEAD.size
    if kind not in KINDS or n > MAX_PAYLOAD or start + n > len(data):
        return None
    payload = data[start:start + n]
    return (kind, n, t_s, payload) if zlib.crc32(payload) == crc else None


def _next_record(data, pos: int) -> int | None:
    """The first offset after ``pos`` at which an intact record starts (a record whose
    head and CRC-32 check out), or None: the resynchronisation after a damaged record."""
    for p in range(pos + 1, len(data) - _HEAD.size + 1):
        if data[p] in KINDS and _record_at(data, p) is not None:
            return p
    return None


def _index(path: Path, data) -> JournalContents:
    if data[:len(MAGIC)] != MAGIC:
        raise InputError(path, "not a taichitrack recording journal")
    first = _record_at(data, len(MAGIC))
    if first is None or first[0] != HEADER:
        raise InputError(path, "holds no intact header: nothing can be recovered")
    try:
        contents = JournalContents(json.loads(first[3]))
    except ValueError:
        raise InputError(path, "holds no intact header: nothing can be recovered") from None
    pos = len(MAGIC) + _HEAD.size + first[1]
    frames = {BACKGROUND: "background", VIDEO: "video"}
    while pos + _HEAD.size <= len(data):
        rec = _record_at(data, pos)
        if rec is not None and rec[0] == EVENT:
            try:
                contents.events.append((rec[2], json.loads(rec[3])))
            except ValueError:
                rec = None
        if rec is None:  # damaged: go on at the next intact record, if any
            nxt = _next_record(data, pos)
            if nxt is None:
                break
            contents.skipped += nxt - pos
            pos = nxt
            continue
        kind, n, t_s, payload = rec
        start = pos + _HEAD.size
        if kind == SERIAL:
            contents.serial.append((t_s, payload))
        elif kind in frames:
            getattr(contents, frames[kind]).append((t_s, start, n))
        pos = start + n
    contents.torn = len(data) - pos
    return contents
