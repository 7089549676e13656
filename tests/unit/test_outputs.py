"""calib.outputs: an output set is the old complete set or the new complete set, never a
mix (exceptions, SIGKILL at random points, an interrupted commit); its manifest is checked
by readers; a second writer is refused; nothing is written through a symlink."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from calib.outputs import MANIFEST, OutputSet, verify_set
from sim.errors import DatasetFormatError, ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _write(out, tag, names=("a.bin", "b.json"), seed=1):
    with OutputSet(out, seed=seed, command="test", meta={"tag": tag}) as s:
        for n in names:
            s.path(n).write_bytes(f"{tag}:{n}".encode() * 1000)
    return out


def test_commit_writes_files_and_a_manifest_of_their_hashes(tmp_path):
    _write(tmp_path, "one")
    man = json.loads((tmp_path / MANIFEST).read_text())
    assert set(man["files"]) == {"a.bin", "b.json"}
    for n, rec in man["files"].items():
        data = (tmp_path / n).read_bytes()
        assert rec["size"] == len(data)
        assert rec["sha256"] == hashlib.sha256(data).hexdigest()
    assert man["seed"] == 1 and man["command"] == "test" and man["code_version"]
    assert verify_set(tmp_path, ["a.bin"])["tag"] == "one"
    assert not (tmp_path / ".isocal-staging").exists()


def test_an_exception_leaves_the_previous_set_untouched(tmp_path):
    _write(tmp_path, "old")
    before = {n: (tmp_path / n).read_bytes() for n in ("a.bin", "b.json", MANIFEST)}
    with pytest.raises(OSError), OutputSet(tmp_path) as s:
        s.path("a.bin").write_bytes(b"new, half written")
        raise OSError(27, "File too large")
    assert {n: (tmp_path / n).read_bytes() for n in before} == before
    assert verify_set(tmp_path)["tag"] == "old"
    assert not (tmp_path / ".isocal-staging").exists()


def test_a_smaller_new_set_removes_the_old_sets_extra_files(tmp_path):
    _write(tmp_path, "old", names=("a.bin", "report.html"))
    _write(tmp_path, "new", names=("a.bin",))
    assert not (tmp_path / "report.html").exists()
    assert verify_set(tmp_path)["tag"] == "new"


def test_readers_refuse_a_changed_missing_or_unmanifested_set(tmp_path):
    with pytest.raises(DatasetFormatError, match="no manifest"):
        verify_set(tmp_path)
    _write(tmp_path, "one")
    with pytest.raises(DatasetFormatError, match="entry for report.html"):
        verify_set(tmp_path, ["report.html"])
    p = tmp_path / "a.bin"
    data = bytearray(p.read_bytes())
    data[5] ^= 1  # same size, other content
    p.write_bytes(bytes(data))
    with pytest.raises(DatasetFormatError, match="sha256"):
        verify_set(tmp_path)
    p.unlink()
    with pytest.raises(DatasetFormatError, match="no file"):
        verify_set(tmp_path)


def test_a_second_writer_is_refused_naming_out(tmp_path):
    with OutputSet(tmp_path), pytest.raises(ParameterError, match="--out.*locked by process "
                                             f"{os.getpid()}"):
        OutputSet(tmp_path).__enter__()
    _write(tmp_path, "after")  # the lock is released at exit


def test_symlinks_in_out_are_replaced_never_written_through(tmp_path):
    outside = tmp_path / "outside.txt"
    outside.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.bin").symlink_to(outside)
    (out / ".isocal-staging").symlink_to(tmp_path)  # a planted staging link
    _write(out, "new")
    assert outside.read_text() == "precious"
    assert not (out / "a.bin").is_symlink()
    assert verify_set(out)["tag"] == "new"
    (out / "b.json").unlink()
    (out / "b.json").symlink_to(outside)
    with pytest.raises(DatasetFormatError, match="symlink"):
        verify_set(out)


def test_an_interrupted_commit_is_rolled_forward_by_the_next_reader(tmp_path, monkeypatch):
    _write(tmp_path, "old")
    import calib.outputs as mod
    real, calls = os.replace, []

    def dying(src, dst):  # the process dies after the first file is in place
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(src, dst)

    monkeypatch.setattr(mod.os, "replace", dying)
    with pytest.raises(KeyboardInterrupt):
        _write(tmp_path, "new")
    monkeypatch.setattr(mod.os, "replace", real)
    assert not (tmp_path / MANIFEST).exists()  # mid-commit: no manifest, readers refuse
    assert verify_set(tmp_path)["tag"] == "new"  # ... until rolled forward
    assert (tmp_path / "b.json").read_bytes().startswith(b"new:")


_WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from calib.outputs import OutputSet
    out, k = sys.argv[1], 0
    rng = np.random.default_rng(int(sys.argv[2]))
    while True:
        k += 1
        with OutputSet(out, meta={"tag": str(k)}) as s:
            for n in ("posterior.nc", "summary.json", "report.html"):
                s.path(n).write_bytes(str(k).encode() * int(rng.integers(1, 400_000)))
""")


@pytest.mark.parametrize("seed", range(4))
def test_sigkill_at_random_points_leaves_old_or_new_never_a_mix(tmp_path, seed):
    rng = np.random.default_rng(seed)
    env = {**os.environ, "PYTHONPATH": ROOT}
    for _ in range(3):
        p = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path), str(seed)],
                             env=env)
        time.sleep(0.6 + rng.uniform(0.0, 0.6))
        p.send_signal(signal.SIGKILL)
        p.wait()
        try:
            man = verify_set(tmp_path)
        except DatasetFormatError:  # killed before its first commit
            assert not (tmp_path / MANIFEST).exists()
            continue
        tag = man["tag"].encode()
        for n in man["files"]:
            data = (tmp_path / n).read_bytes()
            assert data == tag * (len(data) // len(tag)), n  # every file of one run


def test_ensure_room_refuses_a_write_beyond_the_file_size_limit(tmp_path, monkeypatch):
    import errno

    import calib.outputs as mod
    from calib.outputs import ensure_room
    p = tmp_path / "chain.h5"
    p.write_bytes(b"x" * 10_000)
    ensure_room(p, 1000)  # no limit: fine
    monkeypatch.setattr(mod.resource, "getrlimit", lambda _: (200_000, 200_000))
    ensure_room(p, 1000)  # 10 kB + 1.5 kB + 64 kB margin < 200 kB
    with pytest.raises(OSError) as e:
        ensure_room(p, 100_000)  # 10 kB + 150 kB + 64 kB > 200 kB
    assert e.value.errno == errno.EFBIG and e.value.filename == str(p)
    assert "File too large" in e.value.strerror
