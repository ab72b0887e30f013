"""The per-process cache of list pages, keyed by the site's revision (see :class:`PageCache`)."""

from __future__ import annotations

import gzip
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable

GZIP_MIN_BYTES = 4096
"""Answers from this size on are gzip-compressed for clients that accept it (never an event stream)."""
GZIP_LEVEL = 9
"""The compression level of gzipped answers (Starlette's ``GZipMiddleware`` default)."""
GZIP_THREAD_BYTES = 128 * 1024
"""Bodies from this size on are compressed in a worker thread (as ``GZipMiddleware`` does)."""


def accepts_gzip(accept_encoding: str) -> bool:
    """Whether a request's ``Accept-Encoding`` takes gzip, by the rule of ``GZipMiddleware``."""
    return "gzip" in accept_encoding


def gzipped(body: bytes) -> bytes:
    """``body`` gzip-compressed (no timestamp: the same body always gives the same bytes)."""
    return gzip.compress(body, compresslevel=GZIP_LEVEL, mtime=0)


class PageCache:
    """Serialized list pages of one process, keyed by the site's ``revision`` (LRU, bounded in bytes).

    A key holds the site id and revision with the query, so any change of the site,
    its robots or its tasks (which raises the revision in the same transaction, see
    :func:`app.documents.touch`) makes new keys and the old entries simply age out;
    processes never need to tell each other. An entry is never staler than its key:
    the rows are read after the revision, in the same transaction (SQLite) or a
    later statement (PostgreSQL, read committed). ``max_bytes=0`` disables it.
    """

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: OrderedDict[Hashable, bytes] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, key: Hashable) -> bytes | None:
        """The entry of ``key`` (counted as a hit), or None (not counted: :meth:`get_or_make` follows)."""
        with self._lock:
            body = self._items.get(key)
            if body is not None:
                self._items.move_to_end(key)
                self.hits += 1
            return body

    def get_or_make(self, key: Hashable, make: Callable[[], bytes]) -> bytes:
        body = self.get(key)
        if body is not None:
            return body
        with self._lock:
            self.misses += 1
        body = make()
        if len(body) * 8 <= self.max_bytes:  # one page never takes more than an eighth
            with self._lock:
                if key not in self._items:
                    self._items[key] = body
                    self._bytes += len(body)
                while self._bytes > self.max_bytes:
                    _, old = self._items.popitem(last=False)
                    self._bytes -= len(old)
        return body

