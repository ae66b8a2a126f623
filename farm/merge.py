"""The shot summary of a farm render, merged from its chunks.

It has the fields of `fresco render`'s summary (`per_frame` and the totals
cover the frames this farm run wrote, `frames_skipped` the ones it found
already written) and a `farm` block: per chunk, its frames and warm-up,
whether it was rendered or skipped, and every attempt with the worker and
host it ran on, so a retry after a lost worker shows. Per-frame stats are read
from each frame's own stats JSON, written last beside its EXR: a chunk whose
first attempt wrote half its frames before dying and whose retry skipped them
still has all of them.
"""

import json
import os

import chunk_task


def frame_files(job, frame):
    """The EXR and stats JSON of a frame. `fresco farm` expands the output
    pattern itself (`frame_exr`), so that the frame tokens have one
    implementation."""
    exr = job["frame_exr"][str(frame)]
    return exr, os.path.splitext(exr)[0] + ".json"


def is_finished(job, frame):
    """`fresco render --resume`'s rule: the EXR and the stats JSON both exist."""
    return all(os.path.isfile(p) for p in frame_files(job, frame))


def _read_json(path):
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, json.JSONDecodeError):
        return None


def _attempts(records):
    """Start and end records of each attempt, joined by attempt number."""
    by_number = {}
    for r in records:
        a = by_number.setdefault(r.get("attempt"), {"attempt": r.get("attempt")})
        if r.get("event") == "start":
            a.update(worker=r.get("worker"), host=r.get("host"), pid=r.get("pid"))
        elif r.get("event") == "end":
            a.update(exit=r.get("exit"), seconds=r.get("seconds"), error=r.get("error"))
    out = []
    for n in sorted(by_number, key=lambda k: (k is None, k)):
        a = by_number[n]
        # no end record: the worker died (or was killed) during the attempt
        a.setdefault("exit", None)
        a["outcome"] = {0: "ok", 2: "bad input", None: "lost"}.get(a["exit"], "failed")
        out.append(a)
    return out


def chunk_status(skipped, final_attempt):
    if skipped:
        return "skipped"
    if not final_attempt:
        # no attempt log: rendered outside `fresco farm` (`--summarize`)
        return "rendered elsewhere"
    return "rendered" if final_attempt.get("exit") == 0 else "failed"


def merge(job, chunks, skipped_chunks, frames_skipped, seconds_total):
    """The merged summary (a dict) of a farm run over `chunks`.

    `chunks` are (first, last, warmup) triples in frame order;
    `skipped_chunks` the ones whose frames were all written before the run.
    """
    per_frame, params, records, warnings = [], None, [], []
    for first, last, warmup in chunks:
        summary = _read_json(chunk_task.chunk_summary(job["chunks_dir"], first, last))
        if params is None and summary is not None:
            params = summary.get("params")
            # every chunk loads the same stage: one chunk's warnings are the shot's
            warnings = summary.get("warnings", [])
        skipped = (first, last) in skipped_chunks
        attempts = [] if skipped else _attempts(
            chunk_task.read_attempts(chunk_task.attempts_log(job["chunks_dir"], first, last))
        )
        final = attempts[-1] if attempts else {}
        records.append({
            "frames": f"{first}-{last}",
            "warmup": warmup,
            "status": chunk_status(skipped, final),
            "worker": final.get("worker"),
            "host": final.get("host"),
            "seconds": final.get("seconds"),
            "attempts": len(attempts),
            "retries": max(len(attempts) - 1, 0),
            "attempt_log": attempts,
        })
        for frame in range(first, last + 1):
            if frame in frames_skipped:
                continue
            stats = _read_json(frame_files(job, frame)[1])
            if stats is not None:
                per_frame.append(stats)
    written = len(per_frame)
    return {
        "shot": job["shot"],
        "params": params,
        "frames": written,
        "seconds_total": seconds_total,
        "seconds_per_frame": seconds_total / max(written, 1),
        "rays_total": sum(s.get("rays_total", 0) for s in per_frame),
        "frames_skipped": sorted(frames_skipped),
        "warnings": warnings,
        "per_frame": per_frame,
        "farm": {
            "scheduler": job.get("scheduler") or "local",
            "chunk": job["chunk"],
            "warmup": job["warmup"],
            "retries": job["retries"],
            "attempts_total": sum(r["attempts"] for r in records),
            "retries_total": sum(r["retries"] for r in records),
            "chunks": records,
        },
    }


def write_atomically(path, value):
    """JSON to a temporary name in the same folder, then renamed over `path`."""
    tmp = os.path.join(os.path.dirname(path) or ".", f".{os.path.basename(path)}.tmp-{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(value, f, indent=2)
        f.write("\n")
    os.replace(tmp, path)
