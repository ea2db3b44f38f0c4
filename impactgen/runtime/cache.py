"""Where compiled models are cached, and the fingerprint that keys the cache.

The cache root is ``$IMPACTGEN_CACHE`` if set, else ``$XDG_CACHE_HOME/impactgen``, else
``~/.cache/impactgen``.  An entry's key hashes the model (:attr:`derive.ImpactModel.hash`) with
:func:`generator_fingerprint`, the sha256 of everything that shapes the generated code (the
``derive`` package, the emitter and the templates), so a change to any of them builds afresh.
"""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

from impactgen.runtime.output import cache_root

__all__ = ["cache_root", "generator_fingerprint"]


@cache
def generator_fingerprint() -> str:
    """sha256 over the generator's sources: the derive package, the emitter and every template file."""
    import derive
    from impactgen.runtime import codegen

    h = hashlib.sha256()
    roots = {"derive": Path(derive.__file__).resolve().parent, "templates": codegen.TEMPLATES}
    for label, root in roots.items():
        for f in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix != ".pyc"):
            h.update(f"{label}/{f.relative_to(root).as_posix()}".encode())
            h.update(f.read_bytes())
    emitter = Path(codegen.__file__).resolve()
    h.update(b"impactgen/runtime/codegen.py")
    h.update(emitter.read_bytes())
    return h.hexdigest()
