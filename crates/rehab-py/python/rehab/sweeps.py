"""Parameter sweeps that scale out over any ``concurrent.futures.Executor``.

``sweep(fn_or_scenario, params, executor=None, chunksize=1)`` evaluates one job per parameter
set:

- ``fn_or_scenario`` is a picklable callable ``fn(**p) -> result``, or a scenario (a path,
  TOML text or a dict, as for :func:`rehab.sim.run`), in which case each parameter set is a
  dict of dotted overrides (``{"controller.kp": 0.01}``) and the result is the session's
  summary dict;
- ``params`` is an iterable of dicts, or a dict of lists expanded as a grid (cartesian
  product, in key order);
- ``executor``: None runs on local processes (``ProcessPoolExecutor``, one per core);
  anything with ``submit`` works: ``dask.distributed.Client(...).get_executor()``, a
  ``ThreadPoolExecutor``, or Ray through :class:`RayExecutor`;
- ``chunksize``: how many jobs go to the executor as one task (default 1). A task carries its
  scheduling, pickling and result transfer once for the whole chunk, which counts when a job
  is short (a model-plant session is a few tens of ms) and the executor's per-task cost is
  not (Dask's scheduler shares the cores with its workers).

The result is a list of ``(params, result)`` in the order of ``params``, whatever order the
jobs finish in; ``as_frame=True`` (or :func:`to_frame` on the pairs) gives a pandas DataFrame
with one row per session: the overrides, then the summary. ``progress=True`` draws a bar on
stderr as jobs finish; a callable ``progress(done, total)`` gets the counts instead. Sessions are deterministic for a given seed, so a sweep gives the same
numbers on one core, many processes or a cluster.
"""
from __future__ import annotations

import concurrent.futures as cf
import itertools
import os
from typing import Any, Callable, Iterable, Mapping

from .errors import InvalidInputError

__all__ = ["sweep", "grid", "to_frame", "RayExecutor"]


def grid(**axes: Iterable[Any]) -> list[dict[str, Any]]:
    """The cartesian product of named axes: ``grid(a=[1, 2], b=[3])`` → ``[{a:1,b:3}, {a:2,b:3}]``."""
    keys = list(axes)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(list(axes[k]) for k in keys))]


def _expand(params) -> list[dict[str, Any]]:
    """The parameter sets, each checked: a dict of lists is a grid, else an iterable of dicts."""
    if isinstance(params, Mapping):
        for k, v in params.items():
            if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
                raise InvalidInputError(
                    f"`params[{k!r}]` = {v!r}: a grid's axis must be a list of values (params as a dict of lists)"
                )
        return grid(**params)
    if isinstance(params, (str, bytes)) or not isinstance(params, Iterable):
        raise InvalidInputError(
            f"`params` = {params!r}: expected a list of dicts of overrides, or a dict of lists (a grid)"
        )
    out = []
    for i, p in enumerate(params):
        if not isinstance(p, Mapping):
            raise InvalidInputError(
                f"`params[{i}]` = {p!r} ({type(p).__name__}): each parameter set must be a dict, "
                "e.g. {\"controller.kp\": 0.01}"
            )
        out.append(dict(p))
    return out


class _Session:
    """A picklable job: one session of a scenario with overrides → its summary."""

    def __init__(self, scenario):
        from .sim import _scenario

        self.source, self.name = _scenario(scenario)

    def __call__(self, **overrides):
        from .sim import summary

        return summary(self.source, overrides=overrides)


def _call_chunk(fn: Callable[..., Any], chunk: list[dict[str, Any]]) -> list[Any]:
    return [fn(**p) for p in chunk]


def _reporter(progress, total: int):
    """progress(done) for the sweep: None silent; True a bar on stderr (tqdm's when it is
    installed); a callable ``progress(done, total)``."""
    if progress is None or progress is False:
        return lambda done: None, lambda: None
    if callable(progress):
        return lambda done: progress(done, total), lambda: None
    if progress is not True:
        raise InvalidInputError(f"progress: {progress!r} (accepted: None, True or a callable(done, total))")
    try:
        from tqdm.auto import tqdm  # type: ignore[import-untyped]
    except ImportError:
        import sys

        def line(done: int) -> None:
            width = 30
            filled = width * done // max(total, 1)
            end = "\n" if done == total else ""
            sys.stderr.write(f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {done}/{total}{end}")
            sys.stderr.flush()

        return line, lambda: None
    bar = tqdm(total=total, desc="sweep", unit="job")
    return (lambda done: bar.update(done - bar.n)), bar.close


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def to_frame(pairs: list[tuple[dict[str, Any], Any]]):
    """A sweep's ``[(params, result), ...]`` as a pandas DataFrame, one row per job: the
    parameters' columns first (their dotted names), then the result's; a dict result (a
    session's summary) is flattened, nested keys joined by ``.`` (``robot.packages``); any
    other result is one ``result`` column. A field absent from a row is None there."""
    import pandas as pd  # type: ignore[import-untyped]

    rows = []
    for params, result in pairs:
        row = dict(params)
        row.update(_flatten(result) if isinstance(result, Mapping) else {"result": result})
        rows.append(row)
    return pd.DataFrame(rows)


def sweep(
    fn_or_scenario,
    params,
    *,
    executor: cf.Executor | None = None,
    chunksize: int = 1,
    progress: bool | Callable[[int, int], Any] | None = None,
    as_frame: bool = False,
):
    """Run one job per parameter set and return ``[(params, result), ...]`` in input order.

    ``chunksize`` (an int ≥ 1) jobs travel to the executor as one task; anything else raises
    :class:`rehab.InvalidInputError` naming ``chunksize`` before any job runs. ``progress``:
    None (silent), True (a bar on stderr), or ``progress(done, total)`` called in this
    process as jobs finish (a chunk at a time). ``as_frame=True`` returns :func:`to_frame`'s
    DataFrame instead of the pairs."""
    if isinstance(chunksize, bool) or not isinstance(chunksize, int) or chunksize < 1:
        raise InvalidInputError(f"chunksize: {chunksize!r} is out of range (accepted: an int >= 1)")
    jobs = _expand(params)
    report, close = _reporter(progress, len(jobs))
    fn = fn_or_scenario if callable(fn_or_scenario) else _Session(fn_or_scenario)
    own = executor is None
    ex: cf.Executor = (
        executor if executor is not None else cf.ProcessPoolExecutor(max_workers=os.cpu_count() or 1)
    )
    try:
        chunks = [jobs[i : i + chunksize] for i in range(0, len(jobs), chunksize)]
        futures = [ex.submit(_call_chunk, fn, c) for c in chunks]
        size = {f: len(c) for f, c in zip(futures, chunks)}
        done = 0
        report(0)
        for f in cf.as_completed(futures):
            done += size[f]
            report(done)
        results = [r for f in futures for r in f.result()]
    finally:
        close()
        if own:
            ex.shutdown()
    pairs = list(zip(jobs, results))
    return to_frame(pairs) if as_frame else pairs


class RayExecutor(cf.Executor):
    """An ``Executor`` over Ray tasks, so :func:`sweep` runs on a Ray cluster::

        import ray
        ray.init()
        results = rehab.sweep(fn, params, executor=RayExecutor())

    Each ``submit`` becomes a ``ray.remote`` task; the returned future is Ray's own
    ``ObjectRef.future()``. Ray is not a dependency of rehab: import it yourself.
    """

    def __init__(self, **remote_options: Any) -> None:
        import ray  # type: ignore[import-not-found]  # noqa: F401  (fails early, clearly)

        self._opts = remote_options

    def submit(self, fn, /, *args, **kwargs):  # type: ignore[override]
        import ray  # type: ignore[import-not-found]

        task = ray.remote(**self._opts)(fn) if self._opts else ray.remote(fn)
        return task.remote(*args, **kwargs).future()
