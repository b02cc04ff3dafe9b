"""All-or-nothing saved folders: manifests, checksums, schema checks, and a crash at every
file operation of a save (the child process is killed there, as a power cut or kill -9
would stop it: no cleanup runs)."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
from collections.abc import Callable

import pytest

from pdgc_core.core import artifacts
from pdgc_core.core.artifacts import MANIFEST, read_manifest, require, write_folder


def test_write_folder_and_read_manifest_round_trip(tmp_path):
    dest = tmp_path / "art"
    write_folder(dest, {"a.bin": b"\x00\x01", "b.txt": "text", "c.csv": lambda p: p.write_text("x,y\n")})
    assert sorted(p.name for p in dest.iterdir()) == ["a.bin", "b.txt", "c.csv", MANIFEST]
    paths = read_manifest(dest, ["a.bin", "b.txt"], optional=["c.csv", "d"])
    assert paths["a.bin"].read_bytes() == b"\x00\x01" and paths["c.csv"].read_text() == "x,y\n"
    assert set(paths) == {"a.bin", "b.txt", "c.csv"}
    assert [p.name for p in tmp_path.iterdir()] == ["art"]  # no temporary folder left


def test_changed_missing_or_unlisted_files_are_refused_by_name(tmp_path):
    write_folder(tmp_path / "x", {"a.bin": b"abc", "b.txt": "hello"})
    (tmp_path / "x" / "a.bin").write_bytes(b"abd")
    with pytest.raises(ValueError, match=r"a\.bin was changed or damaged after saving"):
        read_manifest(tmp_path / "x", ["a.bin"])
    (tmp_path / "x" / "b.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"b\.txt is missing"):
        read_manifest(tmp_path / "x", ["b.txt"])
    write_folder(tmp_path / "y", {"a.bin": b"abc"})
    with pytest.raises(ValueError, match=r"does not list gp\.json"):
        read_manifest(tmp_path / "y", ["gp.json"])
    (tmp_path / "y" / MANIFEST).write_text("{broken")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_manifest(tmp_path / "y", ["a.bin"])


def test_update_in_place_keeps_other_files_and_drops_unlisted_old_ones(tmp_path):
    (tmp_path / "progress.csv").write_text("steps\n1\n")
    write_folder(tmp_path, {"a": b"1", "b": b"2"})
    write_folder(tmp_path, {"a": b"3"})
    assert (tmp_path / "progress.csv").read_text() == "steps\n1\n"
    assert not (tmp_path / "b").exists() and (tmp_path / "a").read_bytes() == b"3"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "manifest.json", "progress.csv"]


def test_folders_without_manifest_are_read_as_found(tmp_path):
    (tmp_path / "a").write_bytes(b"old")
    assert read_manifest(tmp_path, ["a"])["a"].read_bytes() == b"old"
    with pytest.raises(FileNotFoundError, match="b missing"):
        read_manifest(tmp_path, ["a", "b"])


def test_bad_names_refused(tmp_path):
    for name in ("../x", ".hidden", MANIFEST, "a/b"):
        with pytest.raises(ValueError, match="plain names"):
            write_folder(tmp_path / "z", {name: b""})


def test_saved_files_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        write_folder(tmp_path / "art", {"a": b"1"})
        write_folder(tmp_path / "art", {"a": b"2"})
        from pdgc_core.utils.files import atomic_write

        atomic_write(tmp_path / "f.csv", lambda p: p.write_text("x"))
    finally:
        os.umask(old)
    assert (tmp_path / "art").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "art" / "a").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "art" / MANIFEST).stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "f.csv").stat().st_mode & 0o777 == 0o640


@pytest.mark.parametrize(
    ("data", "fields", "message"),
    [
        ({}, {"a": int}, "field 'a' is missing"),
        ({"a": "1"}, {"a": int}, "field 'a' should be an integer"),
        ({"a": True}, {"a": int}, "field 'a' should be an integer, got True"),
        ({"a": 1}, {"a": float}, None),
        ({"a": None}, {"a": (list, type(None))}, None),
        ([], {"a": int}, "expected a JSON object"),
    ],
)
def test_require(data, fields, message):
    if message is None:
        require(data, fields, "f.json")
    else:
        with pytest.raises(ValueError, match=f"^f.json: {message}"):
            require(data, fields, "f.json")


# --- crashes ------------------------------------------------------------------------------------
CRASH = 86  # exit status of a child killed at the chosen operation


def _crashing_child(n: int, save: Callable[[], object]) -> int:
    """Fork; the child runs ``save`` but dies (``os._exit``) at its ``n``-th file operation,
    after writing half of the file when that operation writes one. Returns the exit status."""
    pid = os.fork()
    if pid:
        _, status = os.waitpid(pid, 0)
        return os.waitstatus_to_exitcode(status)
    try:  # the child: never return into pytest
        count = [0]

        def boundary() -> None:
            count[0] += 1
            if count[0] == n:
                os._exit(CRASH)

        def wrap(owner, name, torn=False):
            original = getattr(owner, name)

            def wrapper(*args, **kwargs):
                if torn and count[0] + 1 == n:  # die in the middle of writing this file
                    path, content = args[0], args[1]
                    data = content if isinstance(content, bytes) else str(content).encode()
                    if callable(content) and not isinstance(content, (bytes, str)):
                        data = b"partial"
                    pathlib.Path(path).write_bytes(data[: len(data) // 2])
                boundary()
                return original(*args, **kwargs)

            setattr(owner, name, wrapper)

        wrap(artifacts, "_write_file", torn=True)
        for name in ("replace", "rename", "unlink", "rmdir"):
            wrap(os, name)
        wrap(shutil, "rmtree")
        wrap(pathlib.Path, "write_text")
        wrap(pathlib.Path, "write_bytes")
        save()
        os._exit(0)
    except BaseException:  # any failure of the child becomes exit status 1
        os._exit(1)


def crash_everywhere(
    folder_of: Callable[[], pathlib.Path],
    save_old: Callable[[], object] | None,
    save_new: Callable[[], object],
    read: Callable[[], object],
    old: object,
    new: object,
    may_refuse: bool,
) -> int:
    """Kill ``save_new`` at each file operation in turn; after each kill, ``read()`` must give
    ``old`` or ``new`` (or, where ``may_refuse``, fail with a clear error), never a mixture;
    and a later save must succeed. Returns the number of operations."""
    n = 0
    while True:
        n += 1
        shutil.rmtree(folder_of(), ignore_errors=True)
        if save_old is not None:
            save_old()
        code = _crashing_child(n, save_new)
        assert code in (0, CRASH), f"the save failed (exit {code}) at operation {n}"
        try:
            got = read()
        except (ValueError, FileNotFoundError) as err:
            assert may_refuse, f"crash at operation {n}: refused ({err}) although a save was complete"
            got = None
        else:
            assert got in (old, new), f"crash at operation {n}: read {got!r}, neither old nor new"
        if code == 0:
            assert got == new
            return n - 1
        save_new()  # what the crash left behind does not block the next save
        assert read() == new


@pytest.mark.parametrize("fresh", [True, False])
def test_crash_at_every_operation_of_write_folder(tmp_path, fresh):
    dest = tmp_path / "art"

    def read():
        paths = read_manifest(dest, ["a.bin", "meta.json"])
        a, meta = paths["a.bin"].read_bytes(), json.loads(paths["meta.json"].read_text())
        assert meta["a"] == a.decode(), "a mixture of two saves"
        return a

    def save(value):
        return lambda: write_folder(dest, {"a.bin": value.encode(), "meta.json": json.dumps({"a": value})})

    ops = crash_everywhere(
        lambda: dest, None if fresh else save("old" * 50), save("new" * 60), read,
        None if fresh else b"old" * 50, b"new" * 60, may_refuse=fresh,
    )  # fmt: skip
    assert ops >= 5


def test_one_file_hash_for_the_whole_package(tmp_path):
    from pdgc_core.utils.files import sha256_bytes, sha256_file

    abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"  # FIPS 180-2's example
    (tmp_path / "abc").write_bytes(b"abc")
    assert sha256_file(tmp_path / "abc") == sha256_bytes(b"abc") == abc
    big = os.urandom(3 << 20)  # more than one block of the streamed read
    (tmp_path / "big").write_bytes(big)
    assert sha256_file(tmp_path / "big") == sha256_bytes(big)
    package = pathlib.Path(artifacts.__file__).parents[1]
    hashing = sorted(
        str(p.relative_to(package)) for p in package.rglob("*.py") if "import hashlib" in p.read_text()
    )
    assert hashing == ["utils/files.py"]
