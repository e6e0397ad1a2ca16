"""The one process pool (auvplan/numerics/parallel.py): its workers die with their parent, however
the parent dies; a batch scheduler's `kill -9` leaves no process behind, nor does it
in the middle of a kernel's compilation (auvplan/numerics/kernels.py).
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from conftest import CONFIGS

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="reads processes from /proc")


def _stat(pid: int):
    """(state, parent id) of a process from /proc, or None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1])


def _children(pid: int) -> list:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st is not None and st[1] == pid and st[0] not in "ZX":
                out.append(int(entry.name))
    return out


def _running(pids) -> list:
    """The processes of ``pids`` still running (a zombie has ended: it only waits to be
    reaped by whoever adopted it).
    """
    return [p for p in pids if (st := _stat(p)) is not None and st[0] not in "ZX"]


def _wait_for(condition, what: str, polls: int = 2000):
    """Poll ``condition`` (every 10 ms, 20 s at most) until it holds."""
    import threading

    tick = threading.Event()
    for _ in range(polls):
        value = condition()
        if value:
            return value
        tick.wait(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_sigkill_of_the_parent_leaves_no_worker(tmp_path):
    """`kill -9` of `auvplan nlp` while its forked cold starts run: every worker is gone
    soon after (the kernel kills them with the parent, PR_SET_PDEATHSIG).
    """
    data = yaml.safe_load((CONFIGS / "paper_mission.yaml").read_text())
    data["vehicle"] = str(CONFIGS / data["vehicle"])
    data["nlp"] = {"nodes": 200, "jobs": 2}   # two workers even on a one-core machine
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(data))
    proc = subprocess.Popen([sys.executable, "-m", "auvplan", "nlp", "m.yaml", "-o", "r.h5"],
                            cwd=tmp_path, stderr=subprocess.DEVNULL)
    try:
        workers = _wait_for(lambda: len(_children(proc.pid)) >= 2 and _children(proc.pid),
                            "the cold-start workers")
        assert proc.poll() is None, "the solve ended before the workers were seen"
    finally:
        proc.kill()
        proc.wait()
    _wait_for(lambda: not _running(workers), "the workers to end after their parent")
    assert not _running(workers)
    assert not (tmp_path / "r.h5").exists()


def test_a_worker_dies_with_its_parent_in_the_library():
    """The same through the library: a parent process that forks a ForkedPool and is
    then SIGKILLed leaves no worker (the pool's workers block in their task).
    """
    code = ("import os, sys, threading\n"
            "from auvplan.numerics.parallel import ForkedPool\n"
            "def task(i):\n"
            "    threading.Event().wait(600)\n"
            "with ForkedPool(task, 2, 2) as pool:\n"
            "    futures = [pool.submit(i) for i in range(2)]\n"
            "    print('submitted', flush=True)\n"
            "    [f.result() for f in futures]\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "submitted"
        workers = _wait_for(lambda: len(_children(proc.pid)) >= 2 and _children(proc.pid),
                            "the workers")
    finally:
        proc.kill()
        proc.wait()
    _wait_for(lambda: not _running(workers), "the workers to end after their parent")


#: A stand-in for the C compiler: writes its output file, starts a child of its own
#: (as gcc starts cc1), tells its and the child's process ids, and waits.
FAKE_CC = """#!/bin/sh
while [ "$#" -gt 0 ]; do [ "$1" = "-o" ] && out="$2"; shift; done
echo partial > "$out"
sleep 600 &
echo "$$ $!" > "$FAKE_PIDS.part" && mv "$FAKE_PIDS.part" "$FAKE_PIDS"
wait
"""


def test_a_compiler_dies_with_its_parent(tmp_path):
    """`kill -9` of a process while it compiles a kernel (auvplan/numerics/kernels.py,
    ``_compile``): the compiler and its child end soon after, and neither the partial
    library in the cache nor the generated source is left.
    """
    cc = tmp_path / "fake-cc"
    cc.write_text(FAKE_CC)
    cc.chmod(0o755)
    pids, cache, tmp = tmp_path / "pids", tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    code = ("import casadi as ca\n"
            "from auvplan.numerics import kernels\n"
            "x = ca.SX.sym('x')\n"
            "kernels._build(ca.Function('fake_kernel', [x], [2 * x]))\n")
    env = {"CC": str(cc), "XDG_CACHE_HOME": str(cache), "TMPDIR": str(tmp),
           "FAKE_PIDS": str(pids)}
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, **env))
    try:
        _wait_for(pids.exists, "the compiler to start")
        compiler = [int(p) for p in pids.read_text().split()]
        assert proc.poll() is None and len(_running(compiler)) == 2
        assert list(cache.rglob("*.tmp")) and list(tmp.iterdir())  # it is at work
    finally:
        proc.kill()
        proc.wait()
    _wait_for(lambda: not _running(compiler), "the compiler to end after its parent")
    _wait_for(lambda: not list(cache.rglob("*.tmp")), "the partial library to go")
    assert not list(tmp.iterdir()) and not list(cache.rglob("*.so"))


def _compilers_in(folder) -> list:
    """Process ids of running compiler passes (cc1) whose command line names ``folder``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if cmd and cmd[0].endswith(b"cc1") and any(str(folder).encode() in a for a in cmd):
            if (st := _stat(int(entry.name))) is not None and st[0] not in "ZX":
                out.append(int(entry.name))
    return out


def test_a_real_compiler_killed_with_its_parent_leaves_no_file(tmp_path):
    """`kill -9` of a process while the system's C compiler compiles a kernel: the
    compiler's passes end, and neither the partial library, the generated source nor
    the compiler's own temporary files (its assembly, its objects) are left.
    """
    from auvplan.numerics import kernels

    if kernels._compiler() is None:
        pytest.skip("no C compiler")
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    tmp.mkdir()
    code = ("import casadi as ca\n"
            "from auvplan.numerics import kernels\n"
            "x = ca.SX.sym('x', 12)\n"
            "y = x\n"
            "for k in range(40):\n"
            "    y = ca.sin(y * (k + 1.5)) + ca.cos(ca.dot(y, y)) * x\n"
            "kernels._build(ca.Function('slow_kernel', [x], [ca.hessian(ca.sum1(y), x)[0]]))\n")
    env = {"XDG_CACHE_HOME": str(cache), "TMPDIR": str(tmp)}
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, **env))
    try:
        compiler = _wait_for(lambda: _compilers_in(tmp), "the compiler to start",
                             polls=12000)
    finally:
        proc.kill()
        proc.wait()
    _wait_for(lambda: not _running(compiler), "the compiler to end after its parent")
    _wait_for(lambda: not list(tmp.iterdir()), "the compiler's files to go")
    assert not list(cache.rglob("*.tmp")) and not list(cache.rglob("*.so"))
