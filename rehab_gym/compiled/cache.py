"""numba's on-disk cache, kept in step with the files a compiled module compiles in."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

#: the line a first use prints while numba compiles (on stderr, once per process)
COMPILING_MESSAGE = "rehab_gym: compiling the simulator for this machine, up to a minute, once"
_announced = False


def announce_if_uncached(module: Path) -> bool:
    """Print :data:`COMPILING_MESSAGE` on stderr (once per process) when ``module`` has no
    numba cache on disk yet, so its first use will compile; returns whether it had none."""
    global _announced
    cache = module.with_name("__pycache__")
    missing = not any(cache.glob(f"{module.stem}.*.nbi"))
    if missing and not _announced:
        print(COMPILING_MESSAGE, file=sys.stderr, flush=True)
        _announced = True
    return missing


def drop_stale_cache(module: Path, dependencies: tuple[Path, ...]) -> bool:
    """numba recompiles a cached function when its own source file changes, not when a
    function it calls from another file does: drop ``module``'s numba cache when one of
    ``dependencies`` changed since the cache was written. Returns True if it dropped it."""
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in dependencies)).hexdigest()
    cache = module.with_name("__pycache__")
    stamp = cache / f"{module.stem}.dependencies.sha256"
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        for stale in cache.glob(f"{module.stem}.*.nb[ic]"):
            stale.unlink()
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only installation: its sources do not change
        pass
    return True
