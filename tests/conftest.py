"""Test configuration: float64 everywhere (library code never flips this switch; tests and the CLI do), and
JAX's persistent compilation cache for the test session.

The cache lives in ``$JAXPRINT_TEST_CACHE_DIR`` (default ``~/.cache/jaxprint/jax-tests``; ``off`` disables it).
It keys every entry by the program, the JAX version and the machine, so a stale entry is never used and the
folder is safe to delete; a second run of the suite then skips most XLA compilation.
"""

import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)


def _cache_dir() -> Path | None:
    value = os.environ.get("JAXPRINT_TEST_CACHE_DIR")
    if value is not None and value.strip().lower() in ("", "off", "0", "none"):
        return None
    if value:
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "jaxprint" / "jax-tests"


_CACHE = _cache_dir()
if _CACHE is not None:
    try:
        _CACHE.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: run without the cache
        _CACHE = None
if _CACHE is not None:
    jax.config.update("jax_compilation_cache_dir", str(_CACHE))
    # cache the many small programs of the suite too (the defaults skip compilations under one second)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
