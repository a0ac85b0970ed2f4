"""The session file: one HDF5 file per session (docs/session-format.md).

- :class:`SessionWriter` creates a file (simulator, importer), atomically.
- :class:`Session` opens one read-only, validated, frames read lazily.
- :func:`write_tracking` adds or replaces the tracker's results (:func:`check_room`
  first: whether it can).
"""

from .format import FORMAT, FORMAT_VERSION, decode_frame, encode_frame
from .reader import Session
from .results import check_room, read_tracking, write_tracking
from .writer import SessionWriter

__all__ = ["FORMAT", "FORMAT_VERSION", "Session", "SessionWriter", "check_room",
           "decode_frame", "encode_frame", "read_tracking", "write_tracking"]
