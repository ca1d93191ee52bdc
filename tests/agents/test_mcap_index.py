"""The packed chunk index: the same file byte for byte, a fraction of the memory."""

import io
import sys

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from agents.mcap_index import PackedChunkIndexes, pack_chunk_indexes
from agents.recording import CHUNK_SIZE, McapRecorder, read_run


def _write(packed: bool, n: int = 3000) -> tuple[bytes, Writer]:
    out = io.BytesIO()
    w = Writer(out, chunk_size=4096, compression=CompressionType.ZSTD)
    if packed:
        assert isinstance(pack_chunk_indexes(w), PackedChunkIndexes)
    w.start(profile="t", library="t")
    schema = w.register_schema("s", "jsonschema", b"{}")
    channels = [w.register_channel(f"/c{k}", "json", schema) for k in range(3)]
    for k in range(n):
        w.add_message(channels[k % 3], log_time=k * 10_000_000, publish_time=k, sequence=k,
                      data=b'{"k":%d,"x":[0.12345678,1.5]}' % k)
    w.finish()
    return out.getvalue(), w


def test_packed_index_writes_the_same_file_byte_for_byte():
    plain, _ = _write(False)
    packed, w = _write(True)
    assert packed == plain
    summary = make_reader(io.BytesIO(packed)).get_summary()
    assert len(summary.chunk_indexes) > 40  # many chunks, all indexed
    assert len(summary.chunk_indexes) == len(getattr(w, "_Writer__chunk_indices"))


def test_packed_index_costs_about_80_bytes_per_chunk_and_no_object():
    packed = PackedChunkIndexes()
    _, w = _write(False)
    indexes = list(getattr(w, "_Writer__chunk_indices"))
    before = sys.getallocatedblocks()
    for index in indexes:
        packed.append(index)
    blocks = sys.getallocatedblocks() - before
    assert blocks <= 2  # the one bytearray (and its buffer), not a block per chunk
    per_chunk = packed.nbytes / len(indexes)
    assert 60 <= per_chunk <= 120, per_chunk  # 3 channels: 8*4 + 4 + 3*10 + 8 + 4+4 + 8*2 + 9 = 107


def test_recorder_files_use_the_packed_index_and_read_back(tmp_path):
    path = tmp_path / "a.mcap"
    with McapRecorder(path, "live", "r1", [0]) as rec:
        assert isinstance(rec.chunk_index, PackedChunkIndexes)
        for k in range(4000):
            rec.tick(0, k, k * 0.01, [0.1 * k, 0.2], [0.3], [0.1], [{"sender": 1, "seq": k, "sample_time": k * 0.01,
                                                                     "age": 0.01, "target": 0.01}])
        chunks = len(rec.chunk_index)
    assert chunks >= 4000 * 150 // CHUNK_SIZE  # the messages are ~200 bytes: several chunks
    with open(path, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) == chunks + 1  # + the last, finished at close
    record = read_run(path)
    assert not record.recovered and len(record.t[0]) == 4000


def test_a_writer_with_messages_already_indexed_is_left_alone():
    w = Writer(io.BytesIO(), chunk_size=64)
    w.start()
    schema = w.register_schema("s", "jsonschema", b"{}")
    ch = w.register_channel("/c", "json", schema)
    for k in range(20):
        w.add_message(ch, log_time=k, publish_time=k, data=b"x" * 40)
    assert pack_chunk_indexes(w) is None  # its list already holds indexes: replacing it would lose them
