"""Output directories (issue 11, items 1, 2 and 6): impactgen never changes a directory it did not
write, the swap is atomic for a reader when the writer is killed at any system call, concurrent
writers are refused cleanly, leftovers of interrupted runs are cleaned, modes follow the umask,
and ``build`` never follows a path out of the directory."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from impactgen.runtime import output
from impactgen.runtime.cbuild import BuildError, build, compiler
from impactgen.runtime.output import OutputError, OutputLockedError, foreign_files, write_atomic
from tests.cli_runner import Result, run_cli
from tests.output_fixtures import files
from tests.paths import ROOT


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root`` (directories as None), for "nothing changed" checks."""
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = p.read_bytes() if p.is_file() else None
    return out


def cli(*args: str, timeout: float = 120) -> Result:
    """``impactgen ARGS`` in-process from the checkout (tests/cli_runner.py; ``timeout`` is kept for the
    call sites' record: an in-process command cannot be killed, the suite's own bound applies)."""
    return run_cli(*args, cwd=ROOT)


# ------------------------------------------------------------------ 1. never destroy a user's files


def test_a_web_app_folder_with_a_manifest_is_refused_and_unchanged(tmp_path: Path) -> None:
    app = tmp_path / "webapp"
    (app / "src").mkdir(parents=True)
    (app / "manifest.json").write_text(json.dumps({"name": "My PWA", "start_url": "/", "icons": []}))
    (app / "src" / "app.js").write_text("console.log('hello')\n")
    (app / "README.md").write_text("# my app\n")
    before = snapshot(app)
    with pytest.raises(OutputError) as err:
        write_atomic(files("new"), app)
    msg = str(err.value)
    assert "src/app.js" in msg and "README.md" in msg and "manifest.json (not an impactgen manifest)" in msg
    assert snapshot(app) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["webapp"]  # no temporary, no lock file left
    r = cli("derive", "bouncing_disk", "--out", str(app))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "src/app.js" in r.stderr
    assert snapshot(app) == before


def test_files_added_to_or_edited_in_real_output_are_kept(tmp_path: Path) -> None:
    out = tmp_path / "gen"
    write_atomic(files("v1"), out)
    assert foreign_files(out) == []
    (out / "notes.txt").write_text("my notes")
    before = snapshot(out)
    with pytest.raises(OutputError, match=r"notes\.txt \(not written by impactgen\)"):
        write_atomic(files("v2"), out)
    assert snapshot(out) == before
    (out / "notes.txt").unlink()
    (out / "model.c").write_text("/* my hand edit */\n")
    before = snapshot(out)
    with pytest.raises(OutputError, match=r"model\.c \(changed since impactgen wrote it\)"):
        write_atomic(files("v2"), out)
    assert snapshot(out) == before
    (out / "model.c").write_bytes(files("v1")["model.c"])
    (out / "casadi" / "mine").mkdir()
    with pytest.raises(OutputError, match=r"casadi/mine/ \(a directory impactgen did not make\)"):
        write_atomic(files("v2"), out)
    assert (out / "casadi" / "mine").is_dir()
    (out / "casadi" / "mine").rmdir()
    (out / "link.c").symlink_to(out / "model.c")
    with pytest.raises(OutputError, match=r"link\.c \(not a regular file\)"):
        write_atomic(files("v2"), out)
    (out / "link.c").unlink()
    write_atomic(files("v2"), out)
    # A manifest of another generator, and a symlink, are foreign too.
    other = tmp_path / "other"
    other.mkdir()
    (other / "manifest.json").write_text(json.dumps({"generator": "webpack", "files": {}}))
    with pytest.raises(OutputError, match="not an impactgen manifest"):
        write_atomic(files("v1"), other)
    link = tmp_path / "link"
    link.symlink_to(out)
    with pytest.raises(OutputError, match="symbolic link"):
        write_atomic(files("v1"), link)


def test_own_output_is_replaced_and_a_file_is_not_a_directory(tmp_path: Path) -> None:
    out = tmp_path / "gen"
    write_atomic(files("v1"), out)
    write_atomic(files("v2"), out)
    assert snapshot(out) == {**{k: v for k, v in files("v2").items()}, "casadi": None}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"]
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    with pytest.raises(OutputError, match="not a directory"):
        write_atomic(files("v1"), plain)
    assert plain.read_text() == "x"
    with pytest.raises(ValueError, match="list every other file"):
        write_atomic({"a.c": b"x", "manifest.json": b'{"generator": "impactgen", "files": {}}'}, tmp_path / "n")


@pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine (CI always has one)")
def test_built_output_stays_ours_and_build_stays_inside(tmp_path: Path) -> None:
    from derive import load_builtin
    from impactgen.runtime import codegen
    out = tmp_path / "disk"
    rendered = codegen.render(load_builtin("wedge_billiard"))
    write_atomic(rendered, out)
    lib = build(out)
    assert lib == out / "libwedge_billiard.so" and foreign_files(out) == []
    record = json.loads((out / "build.json").read_text())
    assert record["generator"] == "impactgen" and set(record["files"]) == {"libwedge_billiard.so"}
    write_atomic(rendered, out)  # re-derive over a built directory: allowed, the library goes
    assert not lib.exists() and not (out / "build.json").exists()
    # A manifest may not send build outside the directory, and must be JSON and complete.
    bad = tmp_path / "bad"
    bad.mkdir()
    outside = tmp_path / "evil.c"
    outside.write_text("int x;\n")
    for text, needle in [
        (json.dumps({"generator": "impactgen", "model": "../evil", "files": {"../evil.c": "0"}}), "identifier"),
        ("{not json", "not a readable JSON manifest"),
        (json.dumps({"generator": "impactgen", "model": "m"}), "incomplete"),
        (json.dumps({"model": "m", "files": {"m.c": "0"}}), "was not written by impactgen"),
    ]:
        (bad / "manifest.json").write_text(text)
        with pytest.raises(BuildError, match=needle):
            build(bad)
        r = cli("build", str(bad))
        assert r.returncode == 2 and "Traceback" not in r.stderr and needle in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "disk", "evil.c"]


# ------------------------------------------------------------------ 2. the swap, killed at every system call

KILL_SCRIPT = textwrap.dedent(
    """
    import os, signal, sys
    sys.path.insert(0, {root!r})
    from impactgen.runtime import output
    from tests.output_fixtures import files

    kind, n, fallback = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1"
    count = [0]

    def trap(fn):
        def wrapped(*args, **kwargs):
            count[0] += 1
            if count[0] == n:
                os.kill(os.getpid(), signal.SIGKILL)
            return fn(*args, **kwargs)
        return wrapped

    if fallback:
        output.exchange = lambda a, b: False
    if kind == "exchange":
        output.exchange = trap(output.exchange)
    else:
        setattr(os, kind, trap(getattr(os, kind)))
    output.write_atomic(files("new"), sys.argv[4])
    print("calls", count[0])
    """
)


@pytest.mark.parametrize("fallback", [False, True], ids=["exchange", "two-renames"])
def test_killed_at_every_system_call_the_directory_is_always_complete(tmp_path: Path, fallback: bool) -> None:
    script = tmp_path / "kill.py"
    script.write_text(KILL_SCRIPT.format(root=str(ROOT)))
    old, new = files("old"), files("new")
    expect_old = snapshot_of(old)
    expect_new = snapshot_of(new)
    kills = 0
    kinds = ["mkdir", "rename", "write", "open", "unlink", "rmdir"] + ([] if fallback else ["exchange"])
    for kind in kinds:
        n = 1
        while True:
            work = tmp_path / f"{kind}{n}"
            work.mkdir()
            out = work / "gen"
            write_atomic(old, out)
            r = subprocess.run(
                [sys.executable, str(script), kind, str(n), "1" if fallback else "0", str(out)],
                capture_output=True,
                text=True,
                timeout=60,
            )
            state = snapshot(out) if out.exists() else None
            if r.returncode == -9:
                kills += 1
                if fallback and state is None:
                    # Between the two renames of the fallback: the next writer restores DIR.
                    assert any(p.name.startswith(".gen.impactgen-old-") for p in work.iterdir())
                else:
                    assert state in (expect_old, expect_new), (kind, n, sorted(state or {}))
                # The next write recovers: complete new output, nothing left beside it.
                write_atomic(new, out)
                assert snapshot(out) == expect_new
                assert sorted(p.name for p in work.iterdir()) == ["gen"], (kind, n)
                n += 1
                continue
            assert r.returncode == 0, r.stderr
            assert snapshot(out) == expect_new
            assert sorted(p.name for p in work.iterdir()) == ["gen"]
            break
    assert kills >= 20  # every kind was hit at least once (write alone several times)


def snapshot_of(fs: dict[str, bytes]) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = dict(fs)
    for rel in fs:
        for parent in Path(rel).parents:
            if str(parent) != ".":
                out[str(parent)] = None
    return dict(sorted(out.items()))


def test_a_leftover_of_a_killed_run_holding_user_files_is_kept(tmp_path: Path) -> None:
    out = tmp_path / "gen"
    write_atomic(files("v1"), out)
    stray = tmp_path / ".gen.impactgen-tmp-1-deadbeef"
    stray.mkdir()
    (stray / "precious.txt").write_text("not impactgen's")
    notes = write_atomic(files("v2"), out)
    assert (stray / "precious.txt").read_text() == "not impactgen's"
    assert any(str(stray) in note for note in notes)


RACE_SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {root!r})
    from impactgen.runtime.output import OutputLockedError, write_atomic
    from tests.output_fixtures import files

    ok = locked = 0
    for _ in range(25):
        try:
            write_atomic(files(sys.argv[1]), sys.argv[2])
            ok += 1
        except OutputLockedError as exc:
            assert "another impactgen process" in str(exc)
            locked += 1
    print(ok, locked)
    """
)


def test_two_racing_writers(tmp_path: Path) -> None:
    script = tmp_path / "race.py"
    script.write_text(RACE_SCRIPT.format(root=str(ROOT)))
    out = tmp_path / "gen"
    procs = [
        subprocess.Popen([sys.executable, str(script), tag, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for tag in ("A", "B")
    ]
    results = [p.communicate(timeout=120) for p in procs]
    total = 0
    for p, (stdout, stderr) in zip(procs, results, strict=True):
        assert p.returncode == 0, stderr.decode()
        ok, locked = map(int, stdout.split())
        assert ok + locked == 25
        total += ok
    assert total >= 2
    assert snapshot(out) in (snapshot_of(files("A")), snapshot_of(files("B")))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen", "race.py"]


def test_a_held_lock_refuses_the_second_writer_by_pid(tmp_path: Path) -> None:
    out = tmp_path / "gen"
    write_atomic(files("v1"), out)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import sys, time; sys.path.insert(0, {str(ROOT)!r}); from pathlib import Path; "
            f"from impactgen.runtime.output import locked\nwith locked(Path({str(out)!r})):\n"
            "    print('held', flush=True); time.sleep(30)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputLockedError, match=f"pid {holder.pid}"):
            write_atomic(files("v2"), out)
        assert snapshot(out) == snapshot_of(files("v1"))
    finally:
        holder.kill()
        holder.wait()
    write_atomic(files("v2"), out)  # a dead holder's lock file does not block
    assert snapshot(out) == snapshot_of(files("v2"))


# ------------------------------------------------------------------ 6. modes


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_modes_follow_the_umask(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        out = tmp_path / "gen"
        write_atomic(files("v1"), out)
        write_atomic(files("v2"), out)
    finally:
        os.umask(old)
    for p in [out, *out.rglob("*")]:
        mode = stat.S_IMODE(p.stat().st_mode)
        assert mode == (0o777 if p.is_dir() else 0o666) & ~umask, (p, oct(mode))


# ------------------------------------------------------------------ checks before work (CLI)


def test_output_paths_are_checked_before_any_long_computation(tmp_path: Path) -> None:
    afile = tmp_path / "a-file"
    afile.write_text("keep")
    # verify takes minutes: a bad --out must fail at once, with one line and exit 2.
    for args, needle in [
        (["verify", "--out", "/proc/impactgen"], "/proc"),
        (["verify", "--out", str(afile)], "not a directory"),
        (["derive", "bouncing_disk", "--out", "/sys/kernel/impactgen"], "/sys"),
        (["derive", "bouncing_disk", "--out", str(afile / "sub")], "is not a directory"),
        (["stability", "wedge_billiard", "--law", "pi", "--figures", str(afile)], "not a directory"),
        (["regen", "--out", str(afile)], "not a directory"),
    ]:
        r = cli(*args, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1 and needle in r.stderr, (args, r.stderr)
    assert afile.read_text() == "keep"


@pytest.mark.parametrize("value", ["0", "-3", "many"])
def test_counts_must_be_positive(value: str) -> None:
    for args in (["verify", "--states", value], ["stability", "disk_on_parabola_vertical", "--bounces", value]):
        r = cli(*args, timeout=60)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert "must be at least 1" in r.stderr or "is not an integer" in r.stderr


def test_unreadable_model_and_missing_build_dir_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"name = '\xe9'\n")
    r = cli("show", str(bad))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "UTF-8" in r.stderr
    r = cli("build", str(tmp_path / "missing"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "no manifest.json" in r.stderr


def test_write_failure_leaves_the_previous_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "gen"
    write_atomic(files("v1"), out)
    calls = {"n": 0}
    real = os.write

    def flaky(fd: int, data: bytes) -> int:
        calls["n"] += 1
        if calls["n"] == 4:
            raise OSError(28, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(output.os, "write", flaky)
    with pytest.raises(OSError, match="No space left"):
        write_atomic(files("v2"), out)
    monkeypatch.undo()
    assert snapshot(out) == snapshot_of(files("v1"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gen"]
