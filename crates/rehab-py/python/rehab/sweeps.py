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
jobs finish in. Sessions are deterministic for a given seed, so a sweep gives the same
numbers on one core, many processes or a cluster.
"""
from __future__ import annotations

import concurrent.futures as cf
import itertools
import os
from typing import Any, Callable, Iterable, Mapping

from .errors import InvalidInputError


def grid(**axes: Iterable[Any]) -> list[dict[str, Any]]:
    """The cartesian product of named axes: ``grid(a=[1, 2], b=[3])`` → ``[{a:1,b:3}, {a:2,b:3}]``."""
    keys = list(axes)
    return [dict(zip(keys, vals)) for vals in itertools.product(*(list(axes[k]) for k in keys))]


def _expand(params) -> list[dict[str, Any]]:
    if isinstance(params, Mapping):
        return grid(**params)
    out = [dict(p) for p in params]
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


def sweep(
    fn_or_scenario, params, *, executor: cf.Executor | None = None, chunksize: int = 1
) -> list[tuple[dict[str, Any], Any]]:
    """Run one job per parameter set and return ``[(params, result), ...]`` in input order.

    ``chunksize`` (an int ≥ 1) jobs travel to the executor as one task; anything else raises
    :class:`rehab.InvalidInputError` naming ``chunksize`` before any job runs."""
    if isinstance(chunksize, bool) or not isinstance(chunksize, int) or chunksize < 1:
        raise InvalidInputError(f"chunksize: {chunksize!r} is out of range (accepted: an int >= 1)")
    jobs = _expand(params)
    fn = fn_or_scenario if callable(fn_or_scenario) else _Session(fn_or_scenario)
    own = executor is None
    ex: cf.Executor = (
        executor if executor is not None else cf.ProcessPoolExecutor(max_workers=os.cpu_count() or 1)
    )
    try:
        chunks = [jobs[i : i + chunksize] for i in range(0, len(jobs), chunksize)]
        futures = [ex.submit(_call_chunk, fn, c) for c in chunks]
        results = [r for f in futures for r in f.result()]
    finally:
        if own:
            ex.shutdown()
    return list(zip(jobs, results))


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
