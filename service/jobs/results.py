"""Results kept apart from the job rows: a row holds the job's state and a small *summary* of its
result (the result document with its box lists emptied, and how many boxes each list has); the box
arrays go to a *result store* as one ``.npz`` per result, in the format ``wfw map --output`` writes
(``solver.results.MapResult.save``: float64 arrays ``{field}_min`` and ``{field}_max`` of shape
(k, n) per box field, e.g. ``inside_min``, ``undecided_max``).

Two stores: files under ``WFW_DATA_DIR/results`` (the default), and a table of chunks in the job
database (the default when it is PostgreSQL, so that workers on other machines need no shared
volume). Another store (S3 or any object store) needs the four methods of :class:`ResultStore`:
``put`` a finished local file under a name, ``open`` a name as a seekable binary file, ``size`` and
``delete``.

Storing a result does not hold the interpreter: the arrays are compressed by zlib, which releases
the GIL, outside any database transaction, so that the job's lease keeper (a thread with its own
connection) renews the lease while a result of millions of boxes is written.
"""

from __future__ import annotations

import glob
import io
import os
import uuid
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

from sqlalchemy import Engine, delete, func, insert, select
from sqlalchemy.orm import Session

from service.jobs.db import ResultChunk

#: Bytes per row of the chunk table, and per read of a streamed download.
CHUNK_BYTES = 4 << 20


# --- splitting a result into its summary and its arrays ------------------------------------------
def split(result: Any) -> tuple[dict[str, Any], dict[str, Any], dict[str, int]]:
    """(summary, arrays, counts) of a solver result. A model with box fields (``_box_fields`` of
    ``solver.results.Traceable``: a map's inside/outside/undecided, a verdict's undecided) has them
    emptied in the summary and given as arrays; anything else is its JSON document, no arrays."""
    import numpy as np

    dump = getattr(result, "model_dump", None)
    stored = getattr(result, "stored_box_fields", None)
    fields = stored() if stored is not None else ()
    if not fields or dump is None:
        return (dump(mode="json") if dump is not None else result), {}, {}
    from solver.results import Boxes

    arrays: dict[str, Any] = {}
    counts: dict[str, int] = {}
    for name in fields:
        boxes = getattr(result, name)
        lo, hi = (boxes.lo, boxes.hi) if len(boxes) else (np.zeros((0, boxes.n)), np.zeros((0, boxes.n)))
        arrays[f"{name}_min"] = np.ascontiguousarray(lo, dtype="<f8")
        arrays[f"{name}_max"] = np.ascontiguousarray(hi, dtype="<f8")
        counts[name] = len(boxes)
    summary = result.model_copy(update={name: Boxes() for name in fields}).model_dump(mode="json")
    return summary, arrays, counts


def write_npz(path: Path, arrays: Mapping[str, Any]) -> None:
    """The arrays as a compressed ``.npz`` (``numpy.savez_compressed``; zlib releases the GIL)."""
    import numpy as np

    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def read_rows(f: BinaryIO, name: str, offset: int, limit: int) -> Any:
    """Rows ``offset`` to ``offset + limit`` of the array ``name`` of an ``.npz`` opened as ``f``,
    decompressing only up to the last row asked for. Returns a (k, n) float64 array."""
    import numpy as np
    from numpy.lib import format as npformat

    with zipfile.ZipFile(f) as z, z.open(f"{name}.npy") as member:
        version = npformat.read_magic(member)
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(member)
        else:
            shape, fortran, dtype = npformat.read_array_header_2_0(member)
        if fortran or len(shape) != 2:
            raise ValueError(f"{name}: expected a C-ordered (k, n) array, got shape {shape}")
        k, n = shape
        start, stop = min(offset, k), min(offset + limit, k)
        row = dtype.itemsize * n
        if stop <= start or row == 0:
            return np.zeros((0, n))
        member.seek(member.tell() + start * row)
        data = member.read((stop - start) * row)
        return np.frombuffer(data, dtype=dtype).reshape(stop - start, n).astype(float)


def new_ref(job_id: str, attempt: int) -> str:
    """A name for one attempt's result (a new one each time: a lost attempt never overwrites)."""
    return f"{job_id}.{attempt}.{uuid.uuid4().hex[:8]}.npz"


# --- the stores --------------------------------------------------------------------------------
class ResultStore:
    """Where box arrays are kept, by name (``ref``)."""

    kind = "abstract"

    def put(self, ref: str, path: Path) -> None:
        """Take the finished file ``path`` (it may be moved) and keep it as ``ref``."""
        raise NotImplementedError

    def open(self, ref: str) -> BinaryIO:
        """``ref`` as a readable, seekable binary file (close it)."""
        raise NotImplementedError

    def size(self, ref: str) -> int:
        raise NotImplementedError

    def delete(self, ref: str) -> None:
        raise NotImplementedError

    def refs(self, prefix: str = "") -> list[tuple[str, float | None]]:
        """Every stored name (that starts with ``prefix``), with the time it was last written
        (seconds since the epoch; None when the store does not know)."""
        raise NotImplementedError


class FileResultStore(ResultStore):
    """One file per result in a folder (``WFW_DATA_DIR/results``)."""

    kind = "files"

    def __init__(self, root: Path):
        self.root = root

    def _path(self, ref: str) -> Path:
        if "/" in ref or "\\" in ref or ref.startswith("."):
            raise ValueError(f"bad result name {ref!r}")
        return self.root / ref

    def put(self, ref: str, path: Path) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        os.replace(path, self._path(ref))  # the temporary file is in the data dir: same file system

    def open(self, ref: str) -> BinaryIO:
        return open(self._path(ref), "rb")

    def size(self, ref: str) -> int:
        return self._path(ref).stat().st_size

    def delete(self, ref: str) -> None:
        self._path(ref).unlink(missing_ok=True)

    def refs(self, prefix: str = "") -> list[tuple[str, float | None]]:
        out = []
        for path in self.root.glob(f"{glob.escape(prefix)}*.npz") if self.root.is_dir() else ():
            try:
                out.append((path.name, path.stat().st_mtime))
            except OSError:  # deleted meanwhile
                pass
        return out


class DatabaseResultStore(ResultStore):
    """The file in rows of ``CHUNK_BYTES`` of the table ``result_chunks`` (written in one
    transaction that touches no job row: the lease keeper's updates do not wait for it on
    PostgreSQL). Reading fetches one chunk at a time."""

    kind = "database"

    def __init__(self, engine: Engine):
        self.engine = engine

    def put(self, ref: str, path: Path) -> None:
        with open(path, "rb") as f, Session(self.engine) as s, s.begin():
            seq = 0
            while chunk := f.read(CHUNK_BYTES):
                s.execute(insert(ResultChunk).values(ref=ref, seq=seq, data=chunk))
                seq += 1
        path.unlink(missing_ok=True)

    def _sizes(self, ref: str) -> list[int]:
        with Session(self.engine) as s:
            rows = s.execute(
                select(ResultChunk.seq, func.length(ResultChunk.data)).where(ResultChunk.ref == ref).order_by(ResultChunk.seq)
            ).all()
        if not rows:
            raise FileNotFoundError(f"no stored result {ref}")
        return [int(n) for _, n in rows]

    def open(self, ref: str) -> BinaryIO:
        return io.BufferedReader(_ChunkReader(self.engine, ref, self._sizes(ref)), buffer_size=1 << 16)  # type: ignore[return-value]

    def size(self, ref: str) -> int:
        return sum(self._sizes(ref))

    def delete(self, ref: str) -> None:
        with Session(self.engine) as s, s.begin():
            s.execute(delete(ResultChunk).where(ResultChunk.ref == ref))

    def refs(self, prefix: str = "") -> list[tuple[str, float | None]]:
        # a result's chunks are written in one transaction: a name seen here is complete
        query = select(ResultChunk.ref).distinct()
        if prefix:
            query = query.where(ResultChunk.ref.startswith(prefix, autoescape=True))
        with Session(self.engine) as s:
            return [(str(ref), None) for ref in s.scalars(query)]


class _ChunkReader(io.RawIOBase):
    """A seekable read-only file over the chunks of one result."""

    def __init__(self, engine: Engine, ref: str, sizes: list[int]):
        super().__init__()
        self.engine, self.ref = engine, ref
        self.starts = [0]
        for n in sizes:
            self.starts.append(self.starts[-1] + n)
        self.pos = 0
        self._seq = -1
        self._data = b""

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def tell(self) -> int:
        return self.pos

    def seek(self, offset: int, whence: int = io.SEEK_SET) -> int:
        base = {io.SEEK_SET: 0, io.SEEK_CUR: self.pos, io.SEEK_END: self.starts[-1]}[whence]
        self.pos = max(0, base + offset)
        return self.pos

    def _chunk(self, seq: int) -> bytes:
        if seq != self._seq:
            with Session(self.engine) as s:
                self._data = s.scalar(
                    select(ResultChunk.data).where(ResultChunk.ref == self.ref, ResultChunk.seq == seq)
                ) or b""
            self._seq = seq
        return self._data

    def readinto(self, buffer: Any) -> int:
        end = self.starts[-1]
        if self.pos >= end:
            return 0
        import bisect

        seq = bisect.bisect_right(self.starts, self.pos) - 1
        data = self._chunk(seq)
        at = self.pos - self.starts[seq]
        n = min(len(buffer), len(data) - at)
        buffer[:n] = data[at : at + n]
        self.pos += n
        return n


def make_result_store(settings: Any, engine: Engine) -> ResultStore:
    """``WFW_RESULT_STORE``: ``files``, ``database``, or ``auto`` (the database when it is
    PostgreSQL, files otherwise)."""
    choice = settings.result_store
    if choice == "auto":
        choice = "database" if engine.dialect.name == "postgresql" else "files"
    if choice == "database":
        return DatabaseResultStore(engine)
    return FileResultStore(settings.data_dir / "results")


def temp_path(settings: Any) -> Path:
    """A new temporary file name in the data dir (where result files are written before they are
    stored)."""
    folder = settings.data_dir / "tmp"
    folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{uuid.uuid4().hex}.npz.part"
