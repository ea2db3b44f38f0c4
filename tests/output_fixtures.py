"""A small impactgen-shaped output for the output-directory tests (imported by their subprocesses,
so it imports nothing heavier than impactgen.runtime.output)."""

from __future__ import annotations

from impactgen.runtime.output import with_manifest


def files(tag: str) -> dict[str, bytes]:
    """Files with a subdirectory (the shape of impactgen derive's output), distinguishable by ``tag``."""
    body = {
        "model.c": f"/* {tag} */\n".encode() * 50,
        "model.h": f"/* {tag} header */\n".encode(),
        "casadi/f.casadi": tag.encode() * 10,
        "casadi/g.casadi": (tag * 2).encode(),
    }
    return with_manifest(body, content=f"test output {tag}")
