"""`BatchWriter`: mcap's Writer fed many pre-serialised messages at once (the only code that touches mcap privates)."""

from __future__ import annotations

import functools
import itertools
import struct

import numpy as np


# --------------------------------------------------------------------------------------
# the mcap Writer, fed pre-serialised messages
# --------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def batch_writer_class():
    from mcap.opcode import Opcode
    from mcap.records import Channel, MessageIndex, MetadataIndex
    from mcap.writer import IndexType, Writer

    u32 = struct.Struct("<I").pack

    def prefixed(text: str) -> bytes:
        b = text.encode()
        return u32(len(b)) + b

    def string_map(d: dict) -> bytes:
        parts = []
        for k, v in d.items():
            kb, vb = k.encode(), v.encode()
            parts += (u32(len(kb)), kb, u32(len(vb)), vb)
        b = b"".join(parts)
        return u32(len(b)) + b

    def record(opcode, body: bytes) -> bytes:
        return struct.pack("<BQ", opcode, len(body)) + body

    class PackedChannel(Channel):
        """A Channel record serialised once, in one piece (the same bytes as its write)."""

        def write(self, stream):
            data = self.__dict__.get("_packed")
            if data is None:
                data = self._packed = record(Opcode.CHANNEL, struct.pack("<HH", self.id, self.schema_id)
                                             + prefixed(self.topic) + prefixed(self.message_encoding)
                                             + string_map(self.metadata))
            stream.write(data)

    class PackedMessageIndex(MessageIndex):
        """A MessageIndex record whose entries from `BatchWriter.add_messages` are kept packed.

        ``packed``: (log time, offset) pairs as little-endian uint64 bytes, in the
        order the messages were added; ``records`` (the base class's tuples) holds
        any added afterwards by `Writer.add_message`. ``write`` gives the bytes the
        base class would for all of them in that order.
        """

        def __init__(self, channel_id: int):
            super().__init__(channel_id=channel_id, records=[])
            self.packed: list[bytes] = []

        def write(self, stream):
            stream.start_record(Opcode.MESSAGE_INDEX)
            stream.write2(self.channel_id)
            stream.write4(sum(map(len, self.packed)) + len(self.records) * 16)
            for b in self.packed:
                stream.write(b)
            if self.records:
                stream.write(struct.pack(f"<{2 * len(self.records)}Q",
                                         *itertools.chain.from_iterable(self.records)))
            stream.finish_record()

    class BatchWriter(Writer):
        """`mcap.writer.Writer` with `add_messages`: many pre-serialised messages at once.

        The file is byte for byte what `Writer.add_message` once per message writes
        (the same Message records, chunk boundaries, message indexes and statistics;
        `tests/test_mcap_log.py` checks it): the Writer still compresses and indexes
        every chunk and writes the summary. Only the per-message Python work (a
        Message object, seven small writes into the chunk's buffer, the size check)
        is done in bulk; channel and metadata records are likewise serialised in one
        piece each (`register_channel`, `add_metadata`: the same bytes too). That
        needs the Writer's private attributes (mcap 1.x: chunk builder, statistics,
        channels, record builder, ...): without them every method falls back to the
        Writer's own.
        """

        _MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log time, publish time

        def _private(self, *names):
            """The Writer's private attributes ``names`` (mcap 1.x; fixed after its __init__), or None when one
            is missing."""
            cache = self.__dict__.setdefault("_private_cache", {})
            if names not in cache:
                got = [getattr(self, "_Writer__" + n, None) for n in names]
                cache[names] = None if any(g is None for g in got) else got
            return cache[names]

        def register_channel(self, topic, message_encoding, schema_id, metadata={}):  # noqa: B006 (as Writer)
            """`Writer.register_channel`, with a channel record serialised in one piece (written twice)."""
            p = self._private("channels", "statistics", "chunk_builder", "maybe_finalize_chunk")
            if p is None:
                return super().register_channel(topic, message_encoding, schema_id, metadata)
            channels, stats, cb, maybe_finalize = p
            channel_id = len(channels) + 1
            channel = PackedChannel(id=channel_id, topic=topic, message_encoding=message_encoding,
                                    schema_id=schema_id, metadata=metadata)
            channels[channel_id] = channel
            stats.channel_count += 1
            cb.add_channel(channel)
            maybe_finalize()
            return channel_id

        def add_metadata(self, name, data):
            """`Writer.add_metadata`, with the record serialised in one piece."""
            p = self._private("flush", "stream", "record_builder", "statistics", "index_types", "metadata_indexes")
            if p is None:
                return super().add_metadata(name, data)
            flush, stream, builder, stats, index_types, indexes = p
            flush()
            offset = stream.tell()
            stats.metadata_count += 1
            builder.write(record(Opcode.METADATA, prefixed(name) + string_map(data)))
            if index_types & IndexType.METADATA:
                indexes.append(MetadataIndex(offset=offset, length=builder.count, name=name))
            flush()

        def add_messages(self, channels, times, sequences, datas) -> None:
            """Messages in order: channel ids, log (= publish) times ns, sequences (arrays) and payloads."""
            cb = getattr(self, "_Writer__chunk_builder", None)
            st = getattr(self, "_Writer__statistics", None)
            size = getattr(self, "_Writer__chunk_size", None)
            finalize = getattr(self, "_Writer__maybe_finalize_chunk", None)
            n = len(datas)
            ch = np.asarray(channels, np.int64)
            tt = np.asarray(times, np.int64)
            sq = np.asarray(sequences, np.int64)
            if n == 0:
                return
            if cb is None or st is None or size is None or finalize is None or not hasattr(cb, "record_writer"):
                for c, t, s, d in zip(ch.tolist(), tt.tolist(), sq.tolist(), datas):
                    self.add_message(c, t, d, t, s)
                return
            # statistics, as add_message keeps them (channel counts in order of first appearance)
            st.message_start_time = int(tt.min()) if st.message_count == 0 else min(st.message_start_time,
                                                                                     int(tt.min()))
            st.message_end_time = max(st.message_end_time, int(tt.max()))
            uniq, first, counts = np.unique(ch, return_index=True, return_counts=True)
            for k in np.argsort(first, kind="stable").tolist():
                st.channel_message_counts[int(uniq[k])] += int(counts[k])
            st.message_count += n
            # records: 31 header bytes + payload; a chunk is finished after the message that takes it past size
            lens = np.fromiter(map(len, datas), np.int64, n) + 31
            cum = np.cumsum(lens)
            pack = self._MESSAGE.pack
            i = 0
            while i < n:
                base = int(cum[i - 1]) if i else 0
                pos = cb.record_writer.count
                j = int(np.searchsorted(cum, size - pos + base, side="right"))
                j = min(max(j, i), n - 1)
                seg = slice(i, j + 1)
                c_seg, t_seg = ch[seg], tt[seg]
                t_list = t_seg.tolist()
                heads = list(map(pack, itertools.repeat(5), (lens[seg] - 9).tolist(), c_seg.tolist(),
                                 sq[seg].tolist(), t_list, t_list))
                buf = [None] * (2 * len(heads))
                buf[::2] = heads
                buf[1::2] = datas[seg]
                offsets = pos + cum[seg] - lens[seg] - base
                if cb.num_messages == 0:
                    cb.message_start_time = int(t_seg.min())
                else:
                    cb.message_start_time = min(cb.message_start_time, int(t_seg.min()))
                cb.message_end_time = max(cb.message_end_time, int(t_seg.max()))
                order = np.argsort(c_seg, kind="stable")
                cs = c_seg[order]
                bounds = np.flatnonzero(np.diff(cs)) + 1
                groups = np.split(order, bounds)
                groups.sort(key=lambda g: g[0])  # channels in order of first appearance, as add_message
                for g in groups:
                    c = int(c_seg[g[0]])
                    index = cb.message_indices.get(c)
                    if not index:
                        index = cb.message_indices[c] = PackedMessageIndex(c)
                    if isinstance(index, PackedMessageIndex) and not index.records:
                        index.packed.append(np.stack([t_seg[g], offsets[g]], axis=1).astype("<u8").tobytes())
                    else:  # entries from add_message come first: keep the order
                        index.records.extend(zip(t_seg[g].tolist(), offsets[g].tolist()))
                cb.num_messages += j + 1 - i
                cb.record_writer.write(b"".join(buf))
                finalize()
                i = j + 1

    return BatchWriter
