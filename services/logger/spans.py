"""The logger's spans, in the runtime's `.spans` format (mpl_runtime::trace, docs/latency.md):
40-byte little-endian records (tick, start, end, seq as u64; kind, topic index + 1 or 0, the
publisher's source id or 0; five zero bytes) appended to `<trace dir>/logger.<pid>.spans`,
so that `trace.json` shows the logger's passes beside the Rust services' ticks."""

import os
import struct

import mpl_schema as schema

KIND = {"wait": 1, "compute": 2, "publish": 3, "receive": 4, "sleep": 5, "notify": 6}
TOPIC = {name: i + 1 for i, name in enumerate(schema.TOPICS)}  # the schema's topic order
RECORD = struct.Struct("<QQQQBBB5x")
BUFFER_SPANS = 4096


class SpanLog:
    """Buffers spans and appends them to the file when the buffer is full and at close.
    Compute spans are the gaps between the other spans of a pass, as in the runtime."""

    def __init__(self, trace_dir: str, service: str = "logger"):
        os.makedirs(trace_dir, exist_ok=True)
        self.path = os.path.join(trace_dir, f"{service}.{os.getpid()}.spans")
        self.buf = bytearray()
        self.n = 0
        self.tick = 0
        self.cursor = None  # end of the last span of the pass: compute starts there
        self.failed = False

    def _push(self, kind: str, start: int, end: int, topic: str | None = None, peer: int = 0, seq: int = 0, tick=None):
        self.buf += RECORD.pack(self.tick if tick is None else tick, start, end, seq, KIND[kind], TOPIC.get(topic, 0), peer)
        self.n += 1
        if self.n >= BUFFER_SPANS:
            self.flush()

    def compute_until(self, now: int):
        """What the pass did since its last span was compute."""
        if self.cursor is not None and now > self.cursor:
            self._push("compute", self.cursor, now)
        self.cursor = now

    def received(self, topic: str, header, wake_ns: int | None, use_ns: int):
        """A message taken at `use_ns`; `wake_ns` is the logger's wakeup for it, if it woke it."""
        self._push("receive", use_ns if wake_ns is None else wake_ns, use_ns, topic, header.source, header.seq, header.tick)

    def published(self, topic: str, seq: int, start: int, sent: int, end: int):
        """A publish from `start`, visible at `sent`, its notify until `end`."""
        self.compute_until(start)
        self._push("publish", start, sent, topic, 0, seq)
        if end > sent:
            self._push("notify", sent, end, topic, 0, seq)
        self.cursor = end

    def waited(self, kind: str, start: int, end: int, topic: str | None = None):
        """A wait for a notice (`wait`) or a timer (`sleep`) from `start` to `end`."""
        self.compute_until(start)
        self._push(kind, start, end, topic)
        self.cursor = end

    def flush(self):
        if self.buf and not self.failed:
            try:
                with open(self.path, "ab") as f:
                    f.write(self.buf)
            except OSError as e:  # a full disk: tracing stops, logging goes on
                print(f"warning: cannot write {self.path} ({e}); tracing stops", flush=True)
                self.failed = True
        self.buf.clear()
        self.n = 0
