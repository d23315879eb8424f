"""MCAP chunks read in file order and merged by log time (trial_log.iter_messages' indexed path).

The mcap reader's log-time order is (log time, chunk offset, position in the chunk), kept by a heap of
Python objects, one per message. Here chunks are read in file order and a message is yielded once no chunk
still to be read starts before it: the same order, with a list sort per chunk (linear on the nearly sorted
messages of a recorded log) and about one chunk in memory for a log written nearly in log-time order.
"""

from __future__ import annotations

import bisect
import math
import struct
from typing import BinaryIO, Iterator, Mapping

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Chunk
from mcap.stream_reader import get_chunk_data_stream


class ChunkOverrunError(ValueError):
    """A chunk's records run past its end: the chunk is damaged."""


_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


def merged_chunks(f: BinaryIO, chunk_indexes, wanted: Mapping[int, str]) -> Iterator[tuple[int, int, str, bytes]]:
    """The messages of every chunk in (log time, chunk offset, position) order (iter_messages)."""
    chunks = sorted(chunk_indexes, key=lambda c: c.chunk_start_offset)
    later_start = [math.inf] * (len(chunks) + 1)  # the earliest start of the chunks after each one
    for i in range(len(chunks) - 1, -1, -1):
        later_start[i] = min(later_start[i + 1], chunks[i].message_start_time)
    buffer: list[tuple[int, int, str, bytes]] = []
    for i, chunk_index in enumerate(chunks):
        buffer.extend(_chunk_messages(f, chunk_index, wanted))
        buffer.sort(key=_log_time)  # stable: file order among equal times; nearly sorted input is linear
        ready = bisect.bisect_right(buffer, later_start[i + 1], key=_log_time)
        yield from buffer[:ready]
        del buffer[:ready]


def _log_time(message: tuple) -> int:
    return message[0]


def _chunk_messages(f: BinaryIO, chunk_index, wanted: Mapping[int, str]) -> list[tuple[int, int, str, bytes]]:
    """(log time ns, publish time ns, topic, payload) of the messages of one chunk on the ``wanted`` channels
    (id -> topic), in file order. The chunk's CRC is checked (mcap's own chunk reader); its records are split
    with struct (MCAP record: opcode u8, length u64, body; a message's body: channel u16, sequence u32, log and
    publish time u64, data), a tenth of the cost of mcap's record objects."""
    f.seek(chunk_index.chunk_start_offset + _RECORD_HEAD.size)
    chunk = Chunk.read(ReadDataStream(f))
    stream, length = get_chunk_data_stream(chunk, validate_crc=True)  # decompressed, CRC checked
    data = stream.read(length)
    messages, position, end = [], 0, len(data)
    message_opcode, head, body_head = Opcode.MESSAGE, _RECORD_HEAD, _MESSAGE_HEAD
    try:
        while position < end:
            opcode, length = head.unpack_from(data, position)
            body = position + head.size
            position = body + length
            if opcode == message_opcode:
                channel_id, _, log_time, publish_time = body_head.unpack_from(data, body)
                topic = wanted.get(channel_id)
                if topic is not None:
                    messages.append((log_time, publish_time, topic, data[body + body_head.size:position]))
    except struct.error:
        position = end + 1  # a record header cut short
    if position != end:
        raise ChunkOverrunError(f"records overrun the chunk at offset {chunk_index.chunk_start_offset}")
    return messages
