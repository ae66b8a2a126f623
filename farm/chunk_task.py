"""One chunk of a farm render, as it runs on a Dask worker.

`render_chunk` runs `fresco render SHOT --frames A-B --warmup K --resume ...`
in a subprocess and reports how it ended. Every attempt is logged to a file in
the shared output folder (`A-B.attempts.jsonl` in the shot's chunks folder),
because an attempt whose worker is killed leaves no other trace: the
scheduler re-runs the task elsewhere and the client only ever sees the last
attempt. The runner merges these logs into the shot's summary.

The runner has this module pickled by value, so the workers need nothing of
the repository on their path; they need the fresco binary and the shared folder
at the same paths as the machine that started the farm.
"""

import json
import os
import socket
import subprocess
import time

# `fresco render`'s exit codes: the work ran, or the input is bad (retrying
# cannot help). Anything else, a crash or a signal, is worth another attempt.
EXIT_OK = 0
EXIT_BAD_INPUT = 2


def chunk_name(first, last):
    return f"{first:04d}-{last:04d}"


def attempts_log(chunks_dir, first, last):
    return os.path.join(chunks_dir, chunk_name(first, last) + ".attempts.jsonl")


def chunk_summary(chunks_dir, first, last):
    return os.path.join(chunks_dir, chunk_name(first, last) + ".summary.json")


def _append(path, record):
    # One short line in O_APPEND mode: attempts of one chunk never overlap
    # (a retry starts after the failure), and readers skip a torn last line.
    with open(path, "a", encoding="utf-8") as log:
        log.write(json.dumps(record) + "\n")


def read_attempts(path):
    """The records of an attempts log, oldest first ([] when absent)."""
    try:
        with open(path, encoding="utf-8") as log:
            lines = log.read().splitlines()
    except FileNotFoundError:
        return []
    records = []
    for line in lines:
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def _worker_address():
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def render_chunk(job, first, last, warmup):
    """Renders frames first..last; returns how the render ended.

    Exit 0 and exit 2 (bad input) are returned; any other ending raises
    RuntimeError so that Dask runs the task again (a builtin, which any
    client unpickles).
    """
    log = attempts_log(job["chunks_dir"], first, last)
    attempt = 1 + sum(1 for r in read_attempts(log) if r.get("event") == "start")
    where = {"worker": _worker_address(), "host": socket.gethostname(), "pid": os.getpid()}
    _append(log, {"event": "start", "attempt": attempt, "time": time.time(), **where})
    if job.get("test_stall_chunk") == first and attempt == 1:
        # Test hook: the first attempt of this chunk waits to be killed, and
        # says which process to kill.
        with open(log[: -len(".attempts.jsonl")] + ".stalled", "w", encoding="utf-8") as f:
            f.write(str(os.getpid()))
        time.sleep(3600)
    command = [
        job["fresco"], "render", job["shot"],
        "--frames", f"{first}-{last}", "--warmup", str(warmup), "--resume", "--quiet",
        *job["render_flags"],
        "-o", job["pattern"],
        "--summary", chunk_summary(job["chunks_dir"], first, last),
    ]
    start = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    seconds = time.monotonic() - start
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    _append(log, {
        "event": "end", "attempt": attempt, "exit": done.returncode,
        "seconds": seconds, "error": errors[-1] if errors else None, **where,
    })
    if done.returncode not in (EXIT_OK, EXIT_BAD_INPUT):
        raise RuntimeError(
            f"fresco render exited {done.returncode}" + (f": {errors[-1]}" if errors else "")
        )
    return {
        "first": first, "last": last, "exit": done.returncode, "attempt": attempt,
        "seconds": seconds, "error": errors[-1] if errors else None, **where,
    }
