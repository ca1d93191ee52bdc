"""agents.memory: a process's own RSS and live C heap, and returning freed heap to the OS."""

import ctypes
import os
import time

import numpy as np
import pytest

from agents import memory

glibc = pytest.mark.skipif(memory._glibc() is None, reason="needs glibc >= 2.33 (mallinfo2, malloc_trim)")


def test_the_resident_set_is_its_anonymous_file_and_shared_parts():
    parts = [memory.rss_kib(field=f) for f in ("RssAnon", "RssFile", "RssShmem")]
    assert all(p is not None and p >= 0 for p in parts) and parts[0] > 0
    assert abs(sum(parts) - memory.rss_kib()) <= 1024  # the kernel's identity, read a few us apart
    block = np.ones(32 * 2**20 // 8)  # 32 MiB touched: anonymous memory
    assert memory.rss_kib(field="RssAnon") - parts[0] >= 30 * 1024
    del block
    assert memory.rss_kib(field="NoSuchField") is None


@glibc
def test_a_known_allocation_shows_in_the_rss_and_in_the_live_heap_and_leaves_the_heap():
    rss0, heap0 = memory.rss_kib(), memory.heap_kib()
    block = np.ones(64 * 2**20 // 8)  # 64 MiB, touched: numpy takes it from malloc (an mmapped chunk)
    rss1, heap1 = memory.rss_kib(), memory.heap_kib()
    assert 60 * 1024 <= rss1 - rss0 <= 72 * 1024
    assert 64 * 1024 <= heap1 - heap0 <= 64 * 1024 + 256
    del block
    assert memory.heap_kib() - heap0 < 1024


@glibc
def test_trim_returns_the_free_pages_that_fragmentation_keeps():
    libc = memory._glibc()
    libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]
    blocks = []
    for _ in range(20000):  # 80 MiB in 4 KiB blocks, touched
        p = libc.malloc(4096)
        ctypes.memset(p, 1, 4096)
        blocks.append(p)
    for k, p in enumerate(blocks):  # free 9 of 10: the survivors pin the heap, free() cannot shrink it
        if k % 10:
            libc.free(p)
    before = memory.rss_kib()
    assert memory.trim()
    after = memory.rss_kib()
    for p in blocks[::10]:
        libc.free(p)
    assert before - after >= 40 * 1024  # most of the 72 MiB freed inside the heap went back to the OS


def test_monitor_samples_on_its_own_thread_until_stopped():
    with memory.MemoryMonitor(period=0.05) as mon:
        time.sleep(0.4)
    n = len(mon.samples)
    time.sleep(0.2)
    assert len(mon.samples) == n >= 5  # stopped: no sample after the block
    summary = mon.summary()
    assert summary["period_s"] == 0.05 and summary["samples"] == mon.samples
    ts = [s[0] for s in summary["samples"]]
    assert ts == sorted(ts) and all(s[1] > 0 and s[3] > 0 and s[4] >= -64 for s in summary["samples"])
    if memory._glibc() is not None:  # what the allocator holds covers what is in use
        assert all(s[5] >= s[2] > 0 for s in summary["samples"])


def test_allocator_choice_and_environment(monkeypatch):
    monkeypatch.setattr(memory, "jemalloc_path", lambda: "/lib/libjemalloc.so.2")
    env, name = memory.allocator_env({})
    assert name == "jemalloc" and env == {"LD_PRELOAD": "/lib/libjemalloc.so.2", "MALLOC_CONF": memory.JEMALLOC_CONF}
    env, _ = memory.allocator_env({"LD_PRELOAD": "/x/libfoo.so", "MALLOC_CONF": "narenas:1"})
    assert env == {"LD_PRELOAD": "/x/libfoo.so /lib/libjemalloc.so.2", "MALLOC_CONF": "narenas:1"}  # the user's kept
    assert memory.allocator_env({"ZENNET_ALLOCATOR": "glibc"}) == ({}, "glibc")
    with pytest.raises(memory.AllocatorError, match="ZENNET_ALLOCATOR=tcmalloc: use auto, jemalloc, glibc"):
        memory.allocator_env({"ZENNET_ALLOCATOR": "tcmalloc"})
    monkeypatch.setattr(memory, "jemalloc_path", lambda: None)
    assert memory.allocator_env({}) == ({}, "glibc")  # auto: glibc (and its trim) where jemalloc is not installed
    with pytest.raises(memory.AllocatorError, match="install libjemalloc2"):
        memory.allocator_env({"ZENNET_ALLOCATOR": "jemalloc"})


_CHILD = r"""
import ctypes, json
import numpy as np
from agents import memory
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
out = {"allocator": memory.allocator(), "heap0": memory.heap_kib(), "held0": memory.held_kib()}
block = np.ones(64 * 2**20 // 8)
out["heap_array"], out["held_array"] = memory.heap_kib(), memory.held_kib()
del block
out["heap_freed"], out["held_freed"] = memory.heap_kib(), memory.held_kib()
blocks = [libc.malloc(16384) for _ in range(4096)]  # 64 MiB in 16 KiB blocks, touched
for b in blocks:
    ctypes.memset(b, 1, 16384)
out["rss_small"] = memory.rss_kib()
for b in blocks:
    libc.free(b)
out["rss_freed"] = memory.rss_kib()  # no trim: jemalloc hands the pages back by itself
small = [libc.malloc(1024) for _ in range(65536)]  # 64 MiB in 1 KiB blocks (slabs of several blocks)
for b in small:
    ctypes.memset(b, 1, 1024)
out["heap_small"], out["held_small"] = memory.heap_kib(), memory.held_kib()
for k, b in enumerate(small):  # free 3 of 4: a survivor in every slab keeps it
    if k % 4:
        libc.free(b)
out["heap_sparse"], out["held_sparse"] = memory.heap_kib(), memory.held_kib()
print(json.dumps(out))
"""


@pytest.mark.skipif(memory.jemalloc_path() is None and os.environ.get("ZENNET_REQUIRE_JEMALLOC") != "1",
                    reason="libjemalloc2 is not installed (apt-get install libjemalloc2); CI requires it")
def test_processes_started_with_the_allocator_environment_run_on_jemalloc_and_return_freed_pages():
    import json
    import os
    import subprocess
    import sys

    env, name = memory.allocator_env({})
    assert name == "jemalloc"
    out = json.loads(subprocess.run([sys.executable, "-c", _CHILD], env={**os.environ, **env}, check=True,
                                    capture_output=True, text=True).stdout)
    assert out["allocator"] == "jemalloc"
    assert 63 * 1024 <= out["heap_array"] - out["heap0"] <= 64 * 1024 + 256  # jemalloc's own count
    assert out["heap_freed"] - out["heap0"] < 1024
    # jemalloc's resident bytes: the touched array while it lives, handed back at once when freed
    assert out["held0"] >= out["heap0"] and out["held_array"] - out["held0"] >= 63 * 1024
    assert out["held_array"] - out["held_freed"] >= 63 * 1024  # (its own metadata may stay: CI saw +2 MiB)
    # fragmentation: the heap in use falls by 3/4, what jemalloc holds does not (it is not the same number)
    assert out["heap_small"] - out["heap_sparse"] >= 46 * 1024
    assert out["held_small"] - out["held_sparse"] < 16 * 1024
    assert out["rss_small"] - out["rss_freed"] >= 56 * 1024  # of the 64 MiB, at once
