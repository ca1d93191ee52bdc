"""A compact in-memory chunk index for long MCAP recordings.

The ``mcap`` writer keeps one ``ChunkIndex`` object per finished chunk until ``finish()`` writes
them into the summary section. Each object (a dataclass, its dict of message-index offsets, its
ints) costs about 0.5 KiB of Python memory, and our chunks are small on purpose (64 KiB, so that a
killed writer loses little): a 100 Hz agent finishes about one chunk a second, the recorder
several, so the index alone made every process grow steadily (measured in ``zennet bench soak``).

:class:`PackedChunkIndexes` takes the writer's place for that list: each index is encoded at once
into its final summary record (the same bytes ``finish()`` would write) and appended to one
bytearray, about 80 bytes per chunk and no Python object per chunk. ``finish()`` iterates over the
list and calls ``write(builder)`` on each item; here the one item writes all records in order, so
the file is byte for byte the one the plain writer produces (tested).
"""

from __future__ import annotations

from mcap.data_stream import RecordBuilder
from mcap.writer import Writer

_ATTRIBUTE = "_Writer__chunk_indices"  # mcap.writer.Writer's private list (mcap 1.x)


class _Records:
    """Stands for all packed indexes at once in ``finish()``'s ``for index in ...: index.write(b)``."""

    def __init__(self, blob: bytearray) -> None:
        self._blob = blob

    def write(self, stream: RecordBuilder) -> None:
        stream.write(bytes(self._blob))


class PackedChunkIndexes:
    """The writer's list of chunk indexes, kept as their encoded summary records."""

    def __init__(self) -> None:
        self._blob = bytearray()
        self.count = 0

    def append(self, index) -> None:
        builder = RecordBuilder()
        index.write(builder)
        self._blob += builder.end()
        self.count += 1

    def __iter__(self):
        return iter([_Records(self._blob)] if self.count else [])

    def __len__(self) -> int:
        return self.count

    @property
    def nbytes(self) -> int:
        return len(self._blob)


def pack_chunk_indexes(writer: Writer) -> PackedChunkIndexes | None:
    """Replace ``writer``'s chunk-index list by a :class:`PackedChunkIndexes` (before the first
    message). None, and the writer left as it is, when this ``mcap`` version keeps its index
    elsewhere: the file is then still correct, only the memory saving is lost."""
    current = getattr(writer, _ATTRIBUTE, None)
    if not isinstance(current, list) or current:
        return None
    packed = PackedChunkIndexes()
    setattr(writer, _ATTRIBUTE, packed)
    return packed
