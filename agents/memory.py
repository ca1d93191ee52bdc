"""A process's own memory, sampled from inside it: what the soak needs to tell a leak from retention.

Four numbers per sample:
- ``rss_kib``: the resident set (/proc/self/status VmRSS), what the operating system charges;
- ``heap_kib``: the C heap in use (jemalloc's ``stats.allocated`` where the run's processes use
  jemalloc, else glibc ``mallinfo2``: allocated bytes in every arena plus the mmapped chunks).
  Zenoh's Rust core and numpy allocate here. None where neither is available;
- ``held_kib``: what the C allocator holds from the system for that heap: jemalloc's
  ``stats.resident`` (its active pages, its metadata and the freed pages it has not purged yet:
  an upper bound of its resident pages), or glibc's arenas plus mmapped chunks (the heap's
  extent: pages inside it that a trim handed back still count). The gap to
  ``heap_kib`` is the allocator's own overhead and retention; RSS growth beyond ``held_kib`` is
  memory no C allocator accounts for (Python's object arenas, thread stacks, first touches of
  pages the allocator already counted, the Rerun bindings' own allocator);
- ``py_blocks``: Python's allocated object blocks (``sys.getallocatedblocks``).

A live heap that stays flat while the RSS grows is memory the allocator keeps after it was freed
(glibc gives every thread its own arena, and Zenoh's connection threads come and go with the
peers), not a leak. With ``trim`` each sample first hands the free pages back (``malloc_trim(0)``,
about 0.2 ms off the tick thread), so that the RSS follows the live heap more closely.

Even trimmed, glibc keeps partly used pages of its arenas, and with peers coming and going the
RSS kept growing (``zennet bench soak``). So the launcher starts the run's processes on jemalloc
when the system has it (Debian/Ubuntu ``libjemalloc2``, BSD-licensed), through ``LD_PRELOAD``,
with freed pages returned at once (``MALLOC_CONF=dirty_decay_ms:0,muzzy_decay_ms:0``); see
:func:`allocator_env`. ``ZENNET_ALLOCATOR=glibc`` keeps glibc; ``=jemalloc`` insists on jemalloc.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import sysconfig
import threading
import time
from functools import lru_cache


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in
                ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
                 "keepcost")]


@lru_cache(maxsize=1)
def _glibc():
    """glibc with ``mallinfo2`` and ``malloc_trim``, or None (musl, macOS, glibc < 2.33)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.mallinfo2.restype = _MallInfo2
        libc.malloc_trim.argtypes = [ctypes.c_size_t]
        return libc
    except (OSError, AttributeError):
        return None


def rss_kib(pid: int | str = "self", field: str = "VmRSS") -> float | None:
    """Resident set size of a process in KiB (None if it is gone or /proc is absent); ``field``
    another line of /proc/<pid>/status in kB, e.g. ``RssAnon`` (its anonymous part)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return float(line.split()[1])
    except OSError:
        return None
    return None


JEMALLOC_CONF = "dirty_decay_ms:0,muzzy_decay_ms:0"  # freed pages go back to the system at once
ALLOCATORS = ("auto", "jemalloc", "glibc")


class AllocatorError(RuntimeError):
    """ZENNET_ALLOCATOR asks for what this machine does not have (names the fix)."""


def jemalloc_path() -> str | None:
    """The system's jemalloc shared library, or None."""
    arch = sysconfig.get_config_var("MULTIARCH") or ""
    for d in (f"/usr/lib/{arch}" if arch else "", "/usr/lib64", "/usr/lib", "/usr/local/lib"):
        path = os.path.join(d, "libjemalloc.so.2")
        if d and os.path.exists(path):
            return path
    return None


def allocator_env(environ: dict | None = None) -> tuple[dict[str, str], str]:
    """Environment for the run's long-lived processes, and the allocator's name ("jemalloc" or
    "glibc"). ``ZENNET_ALLOCATOR``: auto (default: jemalloc if installed), jemalloc, glibc. A
    ``MALLOC_CONF`` the user set is kept; an ``LD_PRELOAD`` is kept and jemalloc added to it."""
    environ = os.environ if environ is None else environ
    choice = environ.get("ZENNET_ALLOCATOR", "auto").strip().lower() or "auto"
    if choice not in ALLOCATORS:
        raise AllocatorError(f"ZENNET_ALLOCATOR={choice}: use {', '.join(ALLOCATORS)}")
    path = jemalloc_path() if sys.platform.startswith("linux") and choice != "glibc" else None
    if path is None:
        if choice == "jemalloc":
            raise AllocatorError("ZENNET_ALLOCATOR=jemalloc: libjemalloc.so.2 not found; install libjemalloc2 "
                                 "(apt-get install libjemalloc2) or unset ZENNET_ALLOCATOR")
        return {}, "glibc"
    preload = " ".join(p for p in (environ.get("LD_PRELOAD", ""), path) if p)
    return {"LD_PRELOAD": preload, "MALLOC_CONF": environ.get("MALLOC_CONF", JEMALLOC_CONF)}, "jemalloc"


@lru_cache(maxsize=1)
def _jemalloc():
    """jemalloc's ``mallctl`` when this process runs on jemalloc, else None."""
    try:
        fn = ctypes.CDLL(None).mallctl
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_char_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t), ctypes.c_void_p,
                   ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


def allocator() -> str:
    """The C allocator of this process: "jemalloc", "glibc" or "other"."""
    return "jemalloc" if _jemalloc() is not None else "glibc" if _glibc() is not None else "other"


def _jemalloc_stat(name: str) -> float | None:
    """One of jemalloc's ``stats.*`` counters in KiB, refreshed first (``epoch``)."""
    mallctl = _jemalloc()
    epoch, size = ctypes.c_uint64(1), ctypes.c_size_t(8)
    if mallctl(b"epoch", None, None, ctypes.byref(epoch), ctypes.sizeof(epoch)) != 0:  # refresh the stats
        return None
    value = ctypes.c_size_t(0)
    if mallctl(f"stats.{name}".encode(), ctypes.byref(value), ctypes.byref(size), None, 0) != 0:
        return None
    return value.value / 1024.0


def _allocator_kib(jemalloc_stat: str, glibc_bytes) -> float | None:
    """A counter of this process's C allocator in KiB: jemalloc's ``stats.<jemalloc_stat>``, or
    ``glibc_bytes(mallinfo2())`` under glibc; None under neither."""
    if _jemalloc() is not None:
        return _jemalloc_stat(jemalloc_stat)
    libc = _glibc()
    if libc is None:
        return None
    return glibc_bytes(libc.mallinfo2()) / 1024.0


def heap_kib() -> float | None:
    """The C heap in use, KiB: jemalloc's allocated bytes, or glibc's allocated bytes of every
    arena plus mmapped chunks."""
    return _allocator_kib("allocated", lambda info: info.uordblks + info.hblkhd)


def held_kib() -> float | None:
    """What the C allocator holds for the heap, KiB: jemalloc's ``stats.resident`` (at least the
    heap in use), or glibc's arena bytes (in use or free, including pages a trim handed back inside
    them) plus mmapped chunks."""
    return _allocator_kib("resident", lambda info: info.arena + info.hblkhd)


def trim() -> bool:
    """Return the C heap's free pages to the operating system (glibc ``malloc_trim(0)``; nothing to
    do under jemalloc, which returns them itself with :data:`JEMALLOC_CONF`)."""
    libc = _glibc()
    if libc is None or _jemalloc() is not None:
        return False
    libc.malloc_trim(0)
    return True


class MemoryMonitor:
    """Samples this process's memory every ``period`` seconds on a daemon thread.

    ``start()``/``stop()`` or a ``with`` block; :meth:`summary` is what goes into the process's report:
    ``{"period_s", "trim", "samples": [[seconds since start, rss_kib, heap_kib, py_blocks,
    released_kib, held_kib], ...]}`` (released: what the trim just before that sample gave back).
    """

    def __init__(self, period: float = 5.0, trim: bool = True) -> None:
        self.period, self.trim = float(period), bool(trim) and allocator() == "glibc"
        self.samples: list[list] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="memory-monitor", daemon=True)
        self._t0 = time.monotonic()

    def sample(self) -> list:
        before = rss_kib()
        if self.trim:
            trim()
        rss = rss_kib()
        released = before - rss if self.trim and before is not None and rss is not None else 0.0
        s = [round(time.monotonic() - self._t0, 3), rss, heap_kib(), sys.getallocatedblocks(), released, held_kib()]
        self.samples.append(s)
        return s

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.sample()

    def start(self) -> "MemoryMonitor":
        self.sample()
        self._thread.start()
        return self

    def stop(self) -> None:
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(timeout=1.0)
            self.sample()

    def __enter__(self) -> "MemoryMonitor":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def summary(self) -> dict:
        return {"period_s": self.period, "trim": self.trim, "allocator": allocator(), "samples": list(self.samples)}
