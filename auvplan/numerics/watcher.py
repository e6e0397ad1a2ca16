"""A compilation that cannot outlive its process: the compiler runs in a session of
its own, watched through a pipe from this process, so that a batch job killed at any
moment (``kill -9`` included) leaves neither a compiler running nor a partial library
nor its generated source.
"""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

#: The shell around a compilation (:func:`compile_watched`): the compiler in the background,
#: and a watcher reading the pipe from this process; at the pipe's end (this process is
#: done with the compiler, or died: ``kill -9`` included) the watcher removes the
#: partial library and the generated source and kills the session's group, the
#: compiler's cc1, as and ld with it. While the shell still waits for it, the compiler's
#: driver is killed first: it is what creates the temporary files in the source's
#: folder, and one created while ``rm`` runs would keep the folder.
_WATCHED = """exec 3<&0
"$@" <&- &
c=$!
{ read -r _ <&3; if kill -0 $$ 2>/dev/null; then kill -KILL "$c" 2>/dev/null; fi
  rm -rf "$AUVPLAN_PART" "$AUVPLAN_SOURCE"; kill -KILL 0; } &
wait "$c"
"""


def compile_watched(cmd: list, source: Path, part: Path, lib: Path, timeout: float,
                    trailer: bytes = b"") -> None:
    """Run the compiler ``cmd``, which reads the directory ``source`` and writes
    ``part``, append ``trailer`` to it, and move ``part`` to ``lib`` (one rename: a
    reader sees the whole library or none), so that none of it outlives this process:
    the compiler in a session of its own, watched through a pipe (:data:`_WATCHED`); a
    batch job killed at any moment leaves neither a compiler running nor a partial
    library nor its source. Raises ``subprocess.CalledProcessError`` or
    ``subprocess.TimeoutExpired``.
    """
    if os.name != "posix":
        subprocess.run(cmd, check=True, capture_output=True, timeout=timeout)
        with open(part, "ab") as fh:
            fh.write(trailer)
        os.replace(part, lib)
        return
    proc = subprocess.Popen(["sh", "-c", _WATCHED, "sh", *cmd], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True,
                            # the compiler's own temporary files (its assembly,
                            # its objects) in the source's folder, which the watcher
                            # removes: a compiler killed leaves none in the system's
                            env=dict(os.environ, AUVPLAN_PART=str(part),
                                     AUVPLAN_SOURCE=str(source), TMPDIR=str(source)))
    try:
        code = proc.wait(timeout=timeout)
        if code != 0:
            raise subprocess.CalledProcessError(code, cmd)
        with open(part, "ab") as fh:
            fh.write(trailer)
        os.replace(part, lib)   # before the watcher's end, which removes part
    finally:
        if proc.poll() is None:  # a time-out or an interrupt: end the compiler now
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            part.unlink(missing_ok=True)
        proc.stdin.close()   # the watcher ends (and removes what is left)
