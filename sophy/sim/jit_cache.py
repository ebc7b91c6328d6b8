"""Numba's on-disk cache, kept true to the sources a compiled function inlines from other files.

Numba checks a cached function against the file it is defined in, not against the files whose
functions it inlines: after an edit to ``sim/ai/steering.py`` the cached ``ai_actions`` of
``sim/ai/driver.py`` would still run the old steering. :func:`drop_stale` keeps a hash of the
sources a package's kernels depend on beside their cache, and drops the cache entries of those
kernels when it changes, so that the next call compiles afresh. (With ``NUMBA_CACHE_DIR`` set the
cache lives elsewhere and is left alone.)
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from sophy.core.paths import write_cache_text


def drop_stale(cache_owner: Path, sources: list[Path]) -> bool:
    """Drop the numba cache entries of the modules in ``cache_owner``'s folder when any of
    ``sources`` changed since the last call; whether it dropped any."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    digest = hashlib.sha1()
    for src in sorted(sources):
        try:
            digest.update(src.name.encode() + src.read_bytes())
        except OSError:
            return False
    cache = cache_owner.parent / "__pycache__"
    stamp = cache / "jit_sources.sha1"
    try:
        if stamp.read_text() == digest.hexdigest():
            return False
    except OSError:
        pass
    dropped = False
    try:
        for entry in cache.iterdir() if cache.is_dir() else ():
            if entry.suffix in (".nbi", ".nbc"):
                entry.unlink(missing_ok=True)
                dropped = True
    except OSError:
        pass  # a read-only install: numba then keeps no cache there either
    write_cache_text(stamp, digest.hexdigest())
    return dropped
