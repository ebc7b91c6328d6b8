"""Process-wide memory allocator settings for the learner.

An update allocates and frees the same few tensors of 0.25-2 MB (a batch of activations, the
``[K, B, N, M]`` quantile differences) hundreds of times a second. With glibc's defaults such
blocks are mmapped or trimmed back to the kernel as soon as they are freed, so every update pays
fresh page faults to zero them again. Raising the mmap and trim thresholds keeps the freed memory
in the heap for the next update: 37 -> 42-44 updates/s for the ``qr_sac`` preset on 2 cores, the
same run measured both ways (``bench/learner_throughput.py``). It costs at most the trim
threshold of retained free memory per process.
"""

from __future__ import annotations

import ctypes
import sys

M_TRIM_THRESHOLD = -1  # glibc's mallopt parameters (malloc.h)
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20  # glibc's ceiling for the dynamic threshold on 64-bit
TRIM_THRESHOLD_BYTES = 128 << 20

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds once per process; False where there is no glibc
    (another libc or OS), which changes nothing but the speed."""
    global _applied
    if _applied is None:
        _applied = False
        if sys.platform.startswith("linux"):
            try:
                libc = ctypes.CDLL("libc.so.6")
                _applied = bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(
                    libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
            except (OSError, AttributeError):
                _applied = False
    return _applied
