"""Sweep throughput (issue #14): sessions per core-second of the embedded default 10 s session
with each plant, on one worker and on two, through ``rehab.sweep`` with local processes and
with a Dask ``LocalCluster`` (one thread per worker process).

The workers are started and warmed (each has run a short session, so its imports and its
OpenBLAS start-up are behind it) before the clock starts; what is timed is ``rehab.sweep`` over
``--sessions`` seeds, ``--repeats`` times, and the best run is reported, once with one job per
task and once with one chunk of jobs per worker (``chunksize``). The rayon rows of the
same figure are ``cargo bench --bench session -- sweep_4_sessions``.

Run: ``python benches/sweep_throughput.py [--sessions 8] [--repeats 3]`` with rehab installed
(``maturin develop --release``) and, for the Dask rows, ``distributed``.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import time

import rehab


def _params(plant: str, n: int, duration_s: float = 10.0) -> list[dict]:
    return [{"session.plant": plant, "session.seed": s, "session.duration_s": duration_s} for s in range(1, n + 1)]


def _timed(executor: cf.Executor, plant: str, n: int, repeats: int, chunksize: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = rehab.sweep(None, _params(plant, n), executor=executor, chunksize=chunksize)
        best = min(best, time.perf_counter() - t0)
        assert len(out) == n
    return best


def _backends(workers: int):
    yield "processes", cf.ProcessPoolExecutor(max_workers=workers), None
    try:
        import distributed
    except ImportError:
        return
    cluster = distributed.LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = distributed.Client(cluster)
    # pure=False: Dask would otherwise key each task by its arguments and hand a repeated
    # sweep its cached results
    yield "dask", client.get_executor(pure=False), (client, cluster)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows: dict[tuple[str, str, int], float] = {}
    for workers in (1, 2):
        for name, ex, owned in _backends(workers):
            # warm every worker: imports, OpenBLAS's threads, the first session's page faults
            rehab.sweep(None, _params("model", 4 * workers, 0.2), executor=ex)
            # one job per task, and one chunk of jobs per worker
            for chunk in (1, max(1, args.sessions // workers)):
                for plant in ("rapier", "model"):
                    wall = _timed(ex, plant, args.sessions, args.repeats, chunk)
                    rows[(name, plant, workers, chunk > 1)] = wall
                    print(
                        f"{name:9} {plant:6} {workers} worker(s), chunksize {chunk}: {args.sessions} sessions "
                        f"in {wall:.3f} s = {args.sessions / wall:.2f} sessions/s, "
                        f"{args.sessions / wall / workers:.2f} per core-second",
                        flush=True,
                    )
            if owned is None:
                ex.shutdown()
            else:
                client, cluster = owned
                client.close()
                cluster.close()
    for name in ("processes", "dask"):
        for plant in ("rapier", "model"):
            for chunked in (False, True):
                one, two = rows.get((name, plant, 1, chunked)), rows.get((name, plant, 2, chunked))
                if one is not None and two is not None:
                    how = "one chunk per worker" if chunked else "one job per task"
                    print(f"{name:9} {plant:6} ({how}): 2 workers give {one / two:.2f}x one")


if __name__ == "__main__":
    main()
