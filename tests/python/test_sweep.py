"""rehab.sweep over executors: local processes, threads and a Dask LocalCluster give the
same numbers (sessions are deterministic for a seed)."""
import concurrent.futures as cf

import pytest

import rehab

PARAMS = {"session.duration_s": [1.0], "controller.reference_n": [4.0, 6.0], "session.seed": [1, 2]}
# what a session measures of the machine it ran on, not of the session
WALL_CLOCK = ("wall_s", "real_time_factor")


def _same_session(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a.keys() - set(WALL_CLOCK):
        assert a[key] == b[key], key


def test_grid_expands_in_key_order():
    assert rehab.grid(a=[1, 2], b=[3]) == [{"a": 1, "b": 3}, {"a": 2, "b": 3}]


def test_function_sweep_keeps_the_input_order():
    def radius(kp):
        return rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03).spectral_radius(kp)

    with cf.ThreadPoolExecutor(2) as ex:
        out = rehab.sweep(radius, [{"kp": k} for k in (0.03, 0.01, 0.02)], executor=ex)
    assert [p["kp"] for p, _ in out] == [0.03, 0.01, 0.02]
    assert out[0][1] > 1.0 > out[2][1] and out[1][1] < 1.0


@pytest.fixture(scope="module")
def local():
    return rehab.sweep(None, PARAMS)  # the embedded default scenario on local processes


def test_scenario_sweep_on_processes_is_deterministic(local):
    assert len(local) == 4
    with cf.ThreadPoolExecutor(2) as ex:
        threads = rehab.sweep(None, PARAMS, executor=ex)
    for (pa, a), (pb, b) in zip(local, threads):
        assert pa == pb
        for key in ("score", "turns", "control_force_mean_n", "radial_error_rms_m"):
            assert a[key] == b[key], key
    # the parameters matter: two references give two different robot forces and speeds
    assert local[0][1]["control_force_mean_n"] != local[2][1]["control_force_mean_n"]
    assert local[0][1]["turns"] < local[2][1]["turns"]


def test_dask_local_cluster_equals_the_local_run(local):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            out = rehab.sweep(None, PARAMS, executor=client.get_executor())
    assert [p for p, _ in out] == [p for p, _ in local]
    for (_, a), (_, b) in zip(local, out):
        for key in ("score", "turns", "control_force_mean_n", "radial_error_rms_m", "triggered_fraction"):
            assert a[key] == b[key], key


def test_bad_override_in_a_sweep_is_an_input_error():
    with pytest.raises(rehab.InvalidInputError, match="tau_s"):
        rehab.sweep(None, [{"session.tau_s": 0.0015}], executor=cf.ThreadPoolExecutor(1))


def test_chunked_sweep_equals_one_job_per_task(local):
    # 4 jobs in chunks of 3: one full chunk and one short, the order kept
    with cf.ThreadPoolExecutor(2) as ex:
        out = rehab.sweep(None, PARAMS, executor=ex, chunksize=3)
    assert [p for p, _ in out] == [p for p, _ in local]
    for (_, a), (_, b) in zip(local, out):
        _same_session(a, b)


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True, None])
def test_a_bad_chunksize_is_refused_by_name_before_any_job_runs(bad):
    ran = []

    def job(x):
        ran.append(x)
        return x

    with cf.ThreadPoolExecutor(1) as ex:
        with pytest.raises(rehab.InvalidInputError, match="chunksize"):
            rehab.sweep(job, [{"x": 1}], executor=ex, chunksize=bad)
    assert ran == []


def test_ray_executor_equals_the_local_run(local):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        out = rehab.sweep(None, PARAMS, executor=rehab.RayExecutor(num_cpus=1))
        radius = rehab.sweep(
            lambda kp: rehab.analysis.TeachingIn(m2=3.0, s2=1200.0, tau=0.03).spectral_radius(kp),
            [{"kp": 0.03}, {"kp": 0.01}],
            executor=rehab.RayExecutor(),
        )
    finally:
        ray.shutdown()
    assert [p for p, _ in out] == [p for p, _ in local]
    for (_, a), (_, b) in zip(local, out):
        _same_session(a, b)
    assert radius[0][1] > 1.0 > radius[1][1]
