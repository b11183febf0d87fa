"""Compilation settings for programs that start JAX themselves (the command line, the test
suite, benchmarks): JAX's persistent compilation cache and XLA's faster-compiling CPU code
generator. A library import changes neither; call these before the first computation. The
command line uses the cache only (``dqjax.cli.common.start_jax``); the test suite both.

- :func:`use_cache` keeps compiled kernels in JAX's persistent compilation cache, so that a
  second run does not compile again: ``$DQJAX_CACHE_DIR``, else
  ``$XDG_CACHE_HOME/dqjax/jax``, else ``~/.cache/dqjax/jax``; ``DQJAX_NO_CACHE=1`` turns it
  off.
- :func:`fast_compile` adds ``--xla_cpu_use_fusion_emitters=false`` to ``XLA_FLAGS``: XLA's
  CPU back end then generates each fusion with its classic elemental emitter instead of the
  newer MLIR fusion emitters, which compiles the filters' first calls faster
  (``benchmarks/bench_compile.py``). XLA aborts the process on a flag it does not know, so
  the flag is first tried in a subprocess (once per jaxlib version when the cache directory
  is available); a jaxlib without it is left alone.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["FAST_COMPILE_FLAGS", "cache_dir", "fast_compile", "use_cache"]

FAST_COMPILE_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)
"""The XLA flags that compile the CPU kernels faster."""


def cache_dir() -> str | None:
    """Where JAX's persistent compilation cache is kept (module doc), or ``None`` when
    ``DQJAX_NO_CACHE`` is set."""
    if os.environ.get("DQJAX_NO_CACHE", "") not in ("", "0"):
        return None
    if os.environ.get("DQJAX_CACHE_DIR"):
        return os.environ["DQJAX_CACHE_DIR"]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "dqjax", "jax")


def use_cache(path: str | None = None, min_compile_seconds: float = 0.0) -> str | None:
    """Turns on JAX's persistent compilation cache at ``path`` (default :func:`cache_dir`),
    also as ``dqjax.use_cache()``: a notebook or script that calls it first compiles each
    of its programs once, ever, and a later process with the same shapes loads them
    (every program: ``min_compile_seconds=0``, the command line's setting; a loaded one
    costs milliseconds). Returns the directory used, or ``None`` (turned off by
    ``DQJAX_NO_CACHE``, or the directory cannot be created: a read-only home runs without
    it, with a message on stderr). It caches every JAX program of the process, not only
    dqjax's: JAX's own setting (``jax_compilation_cache_dir``)."""
    path = cache_dir() if path is None else path
    if path is None:
        return None
    import jax

    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        print(f"dqjax: compilation cache off ({path}: {e.strerror})", file=sys.stderr)
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", min_compile_seconds)
    return path


def _supported(flags: tuple[str, ...]) -> bool:
    """Whether this jaxlib's XLA accepts ``flags`` (tried in a subprocess; cached in the
    cache directory per jaxlib version)."""
    import jaxlib

    d = cache_dir()
    key = f"xla-flags-{jaxlib.__version__}-{'-'.join(f.strip('-') for f in flags)}"
    marker = os.path.join(os.path.dirname(d), key) if d else None
    if marker and os.path.exists(marker):
        with open(marker) as fh:
            return fh.read().strip() == "ok"
    env = {**os.environ, "XLA_FLAGS": " ".join(flags), "JAX_PLATFORMS": "cpu"}
    probe = "import jax.numpy as jnp; (jnp.ones(2) + 1).block_until_ready()"
    try:
        ok = (
            subprocess.run(
                [sys.executable, "-c", probe], env=env, capture_output=True, timeout=120
            ).returncode
            == 0
        )
    except (OSError, subprocess.SubprocessError):
        return False
    if marker:
        try:
            os.makedirs(os.path.dirname(marker), exist_ok=True)
            with open(marker, "w") as fh:
                fh.write("ok" if ok else "unsupported")
        except OSError:
            pass
    return ok


def fast_compile(extra: tuple[str, ...] = ()) -> list[str]:
    """Adds :data:`FAST_COMPILE_FLAGS` and ``extra`` to ``XLA_FLAGS`` where this jaxlib
    accepts them and ``XLA_FLAGS`` does not already set them (a user's own setting wins).
    Effective only before JAX's first computation in this process (XLA reads its flags
    once, when the backend starts). Returns the flags added."""
    current = os.environ.get("XLA_FLAGS", "")
    names = {f.split("=")[0] for f in current.split()}
    new = tuple(f for f in FAST_COMPILE_FLAGS + extra if f.split("=")[0] not in names)
    if not new or not _supported(new):
        return []
    os.environ["XLA_FLAGS"] = (current + " " + " ".join(new)).strip()
    return list(new)
