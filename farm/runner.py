"""`fresco farm`'s runner: a shot's chunks as tasks on Dask distributed.

`fresco farm` checks the command line and the shot, then runs this script in
the project's venv with the job as JSON on stdin (absolute paths, each frame's
EXR path, the render flags every chunk gets). The runner splits the frame range into chunks,
skips those whose frames are all written already, submits the others as
`chunk_task.render_chunk` tasks (retried on a crash or a lost worker, not on
bad input) to an embedded LocalCluster or to `--scheduler`, shows chunks and
frames done, and writes the shot's summary merged from the chunks'.

Errors go to the user as one `fresco farm: error: ...` line with exit 2.
"""

import json
import logging
import os
import sys
import time

import chunk_task
import merge


class FarmError(Exception):
    """Something to tell the user in one line; exit 2."""


def chunks_of(first, last, size, warmup):
    """(first, last, warmup) of each chunk. A chunk's warm-up never reaches
    before the range's first frame, which an uninterrupted render of the
    range starts cold from."""
    return [
        (a, min(a + size - 1, last), min(warmup, a - first))
        for a in range(first, last + 1, size)
    ]


def chunks_folder(summary_path):
    """`out/helico.summary.json` -> `out/helico.chunks`: the chunks' own
    summaries and attempt logs, beside the shot's summary."""
    name = os.path.basename(summary_path)
    base = name[: -len(".summary.json")] if name.endswith(".summary.json") else os.path.splitext(name)[0]
    return os.path.join(os.path.dirname(summary_path), base + ".chunks")


def connect(job):
    """A Dask client on `--scheduler`, or on a local cluster of processes
    (cores / threads-per-render workers, one chunk at a time each)."""
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError:
        raise FarmError(
            f"the venv's Python ({sys.executable}) has no 'distributed' (Dask); run tools/bootstrap.sh"
        ) from None
    # Let a chunk whose worker dies be re-run as often as one that fails.
    dask.config.set({"distributed.scheduler.allowed-failures": job["retries"]})
    if job["scheduler"]:
        try:
            return Client(job["scheduler"], timeout=job["connect_timeout"]), None
        except (OSError, TimeoutError, ValueError) as e:
            raise FarmError(
                f"--scheduler {job['scheduler']}: no scheduler answered within "
                f"{job['connect_timeout']:g} s ({type(e).__name__})"
            ) from None
    workers = max(1, (os.cpu_count() or 1) // job["threads"])
    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True,
        dashboard_address=None, silence_logs=logging.CRITICAL,
    )
    return Client(cluster), cluster


def render_chunk(job, first, last, warmup):
    """The task. Defined here, in `__main__`, because Dask pickles a graph
    that mentions `__main__` with cloudpickle, which then carries
    `chunk_task` by value (registered below); a graph naming only
    importable functions is pickled by reference, which a worker started
    elsewhere cannot resolve."""
    return chunk_task.render_chunk(job, first, last, warmup)


class Progress:
    """Chunks and frames done, on one line rewritten in place on a terminal,
    a line per change otherwise."""

    def __init__(self, job, chunks, quiet):
        self.job, self.chunks, self.quiet = job, chunks, quiet
        self.frames = job["last"] - job["first"] + 1
        self.tty = sys.stderr.isatty()
        self.shown = None

    def note(self, line):
        if not self.quiet:
            print(("\r\x1b[K" if self.tty else "") + f"fresco farm: {line}", file=sys.stderr, flush=True)
            self.shown = None

    def update(self, chunks_done):
        frames_done = sum(
            merge.is_finished(self.job, f) for f in range(self.job["first"], self.job["last"] + 1)
        )
        state = (chunks_done, frames_done)
        if self.quiet or state == self.shown:
            return
        self.shown = state
        line = f"fresco farm: {chunks_done}/{len(self.chunks)} chunks, {frames_done}/{self.frames} frames"
        if self.tty:
            print("\r\x1b[K" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self):
        if self.tty and not self.quiet and self.shown is not None:
            print(file=sys.stderr)


def render_chunks(client, job, todo, progress, already_done):
    """Submits the chunks to render and waits for them, showing progress;
    returns one sentence per chunk that failed."""
    futures = {}
    for first, last, warmup in todo:
        # a new run's attempts start from 1
        log = chunk_task.attempts_log(job["chunks_dir"], first, last)
        if os.path.exists(log):
            os.remove(log)
        future = client.submit(
            render_chunk, job, first, last, warmup,
            key=f"fresco-chunk-{first}-{last}-{os.getpid()}-{time.time_ns()}",
            retries=job["retries"], pure=False,
        )
        futures[future] = (first, last)
    from distributed import wait

    pending, failures = set(futures), []
    progress.update(already_done)
    while pending:
        try:
            done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for future in done:
            first, last = futures[future]
            try:
                result = future.result()
            except Exception as e:  # a chunk out of retries: say which, go on with the rest
                log = chunk_task.attempts_log(job["chunks_dir"], first, last)
                tries = sum(r.get("event") == "start" for r in chunk_task.read_attempts(log))
                failures.append((first, f"frames {first}-{last} failed after {tries} attempts: "
                                 f"{' '.join(str(e).split())}"))
                continue
            if result["exit"] != chunk_task.EXIT_OK:
                failures.append((first, f"frames {first}-{last}: {result['error'] or 'fresco render exited 2'}"))
                continue
            progress.note(
                f"frames {first}-{last} done on {result['worker'] or 'a worker'} "
                f"({result['host']}, attempt {result['attempt']}, {result['seconds']:.1f} s)"
            )
        progress.update(len(futures) - len(pending) + already_done)
    progress.close()
    return [message for _, message in sorted(failures)]  # in frame order, however they finished


def summarize(job, chunks, written, start):
    """`--summarize`: the merged summary of chunks rendered elsewhere."""
    missing = [f for f in range(job["first"], job["last"] + 1) if f not in written]
    if missing:
        shown = ", ".join(map(str, missing[:8])) + (", ..." if len(missing) > 8 else "")
        raise FarmError(f"--summarize: {len(missing)} frames are not written yet ({shown})")
    summary = merge.merge(job, chunks, set(), set(), time.monotonic() - start)
    merge.write_atomically(job["summary"], summary)
    if not job["quiet"]:
        print(f"fresco farm: summary of {summary['frames']} frames: {job['summary']}", file=sys.stderr)


def run(job):
    start = time.monotonic()
    job["chunks_dir"] = chunks_folder(job["summary"])
    stall = os.environ.get("FRESCO_FARM_TEST_STALL")
    job["test_stall_chunk"] = int(stall) if stall else None
    chunks = chunks_of(job["first"], job["last"], job["chunk"], job["warmup"])
    frames_skipped = {
        f for f in range(job["first"], job["last"] + 1) if merge.is_finished(job, f)
    }
    if job.get("summarize"):
        # every frame is in the summary, as if this run had written them
        summarize(job, chunks, frames_skipped, start)
        return
    skipped = {(a, b) for a, b, _ in chunks if all(f in frames_skipped for f in range(a, b + 1))}
    todo = [c for c in chunks if (c[0], c[1]) not in skipped]

    progress = Progress(job, chunks, job["quiet"])
    if skipped:
        progress.note(f"{len(skipped)} of {len(chunks)} chunks already written, skipped")
    failures = []
    if todo:  # a finished shot needs no cluster
        client, cluster = connect(job)
        try:
            import cloudpickle

            # Workers on other machines do not have farm/ on their path.
            cloudpickle.register_pickle_by_value(chunk_task)
            # folders only once the scheduler answered: a refused farm leaves nothing
            os.makedirs(job["chunks_dir"], exist_ok=True)
            os.makedirs(os.path.dirname(merge.frame_files(job, job["first"])[0]), exist_ok=True)
            failures = render_chunks(client, job, todo, progress, len(skipped))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()

    summary = merge.merge(job, chunks, skipped, frames_skipped, time.monotonic() - start)
    merge.write_atomically(job["summary"], summary)
    if failures:
        raise FarmError("; ".join(failures))
    if not job["quiet"]:
        print(
            f"fresco farm: {summary['frames']} frames written in {len(todo)} chunks "
            f"({summary['farm']['retries_total']} retries), {len(frames_skipped)} already written; "
            f"summary {job['summary']}",
            file=sys.stderr,
        )


def main():
    # Dask's own logging would print tracebacks of lost workers and closed
    # connections; the runner reports what matters itself.
    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        if len(sys.argv) != 1 or sys.stdin.isatty():
            raise FarmError("runner.py reads its job as JSON on stdin: run it through `fresco farm`")
        try:
            job = json.loads(sys.stdin.read())
        except json.JSONDecodeError:
            raise FarmError("the job on stdin is not JSON: run runner.py through `fresco farm`") from None
        run(job)
    except FarmError as e:
        print(f"fresco farm: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fresco farm: error: interrupted", file=sys.stderr)
        return 2
    except Exception as e:  # never a traceback at the user: one line, exit 2
        print(f"fresco farm: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
