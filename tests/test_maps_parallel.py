"""The map's jet on workers: fixed blocks of grid rows, the same bytes here, on forked processes, on threads and
on a running cluster; the choice made once; the engine's rule (too little work runs here, says so)."""

import numpy as np
import pytest

from geoswarm.runtime import engine
from geoswarm.runtime.maps import parallel, pooled
from geoswarm.runtime.maps.parallel import row_blocks, run_blocks
from geoswarm.runtime.maps.pooled import cells, jet_block, jet_map, plan_jet
from geoswarm.runtime.sensing import jet_curvature

GX, GY = np.linspace(-1.8, 1.8, 36), np.linspace(-1.6, 1.6, 30)


@pytest.fixture(autouse=True)
def free_cores(monkeypatch):
    """The tests run the pool whatever the machine's load (the busy-cores rule has a test of its own)."""
    monkeypatch.setattr(parallel, "BUSY_LOAD", float("inf"))


def samples(sigma=0.0, n=8000, seed=0):
    """Scattered samples of sin(x/2) + cos(y/2) on [-2, 2]², their chart points and heights noisy by sigma."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-2, 2, (n, 2))
    z = np.sin(xy[:, 0] / 2) + np.cos(xy[:, 1] / 2)
    return np.column_stack([xy + sigma * rng.standard_normal(xy.shape), z + sigma * rng.standard_normal(n)])


def same(a, b):
    return a.tobytes() == b.tobytes()


def test_row_blocks_are_whole_rows_of_the_grid_and_cover_it_once():
    assert row_blocks((30, 36), 200) == [(36 * r, min(36 * (r + 5), 30 * 36)) for r in range(0, 30, 5)]
    assert row_blocks((30, 36), 10) == [(36 * r, 36 * (r + 1)) for r in range(30)]  # at least a row
    assert row_blocks((30, 36), 10**6) == [(0, 30 * 36)]


@pytest.mark.parametrize("sigma", [0.0, 1e-3])
def test_one_block_is_one_library_call_with_the_choice_made_once(sigma, monkeypatch):
    """A grid within one block is exactly one library call at the map's plan, made once over every cell
    (pooled.jet_plan: radius, degree and share cells)."""
    pts = samples(sigma)
    at = cells(GX, GY)
    plan = plan_jet(pts, at, (sigma, sigma), None, None).chosen
    again = pooled.jet_plan(pts, at, sigma, sigma)
    assert (plan.radius, plan.degree, plan.share) == (again.radius, again.degree, again.share)
    one = jet_curvature(pts, at, sigma, sigma, plan.radius, plan.degree, model=pooled.MODEL, share=plan.share)
    K, E = jet_block(at, (pts, plan_jet(pts, at, (sigma, sigma), None, None)))
    assert same(K, one.K) and same(E, one.E)
    got = jet_map([pts], GX, GY, (sigma, sigma))
    covered = np.isfinite(one.K) & np.isfinite(one.E)
    assert same(got.K.ravel(), np.where(covered, one.K, np.nan)) and got.choice.radius == plan.radius


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["processes", "threads"])
def test_the_blocks_give_the_same_bytes_here_and_on_two_workers(kind, monkeypatch, capsys):
    """Many blocks (a few grid rows each), here and on two local workers, in whatever order they finish:
    byte-identical K and E; each block is the library call on its cells with the plan's radius, degree
    and share cells."""
    monkeypatch.setenv(engine.KIND_ENV, kind)
    monkeypatch.setattr(pooled, "JET_BLOCK", 150)
    monkeypatch.setattr(parallel, "POOL_PAYS_S", 0.0)
    pts = samples(1e-3)
    here = jet_map([pts], GX, GY, (1e-3, 1e-3))
    there = jet_map([pts], GX, GY, (1e-3, 1e-3), workers=2)
    assert same(here.K, there.K) and same(here.E, there.E)
    assert capsys.readouterr().err == ""  # it ran on the workers
    plan = plan_jet(pts, cells(GX, GY), (1e-3, 1e-3), None, None).chosen
    at = cells(GX, GY)
    blocks = [
        jet_curvature(pts, at[a:b], 1e-3, 1e-3, plan.radius, plan.degree, pooled.MODEL, plan.share)
        for a, b in row_blocks((len(GY), len(GX)), 150)
    ]
    K = np.concatenate([b.K for b in blocks])
    ok = np.isfinite(K) & np.isfinite(np.concatenate([b.E for b in blocks]))
    assert same(here.K.ravel(), np.where(ok, K, np.nan))
    # another blocking differs from it in round-off only (the library batches its balls)
    one = jet_curvature(pts, at, 1e-3, 1e-3, plan.radius, plan.degree, pooled.MODEL, plan.share).K
    assert np.allclose(K, one, rtol=1e-9, atol=1e-12, equal_nan=True)
    assert there.choice.cpu_s > 0


def job(x, shared):
    return x * shared


def test_run_blocks_keeps_the_order_and_runs_too_little_work_here_with_one_note(monkeypatch, capsys):
    assert [d.value for d in run_blocks(job, [1, 2, 3], 10)] == [10, 20, 30]
    assert capsys.readouterr().err == ""
    got = run_blocks(job, [1, 2, 3], 10, workers=2, what="the test's jobs")
    assert [d.value for d in got] == [10, 20, 30] and not any(d.elsewhere for d in got)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the test's jobs: 3 block(s)" in err and "serially" in err
    monkeypatch.setattr(parallel, "POOL_PAYS_S", 0.0)
    got = run_blocks(job, list(range(8)), 3, workers=2)
    assert [d.value for d in got] == [3 * i for i in range(8)]
    assert not got[0].elsewhere and all(d.elsewhere for d in got[1:])  # the first one is timed here
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_the_blocks_give_the_same_bytes_on_a_running_cluster(monkeypatch):
    """A real Dask cluster on 127.0.0.1: the samples and the plan scattered to every worker once, every block
    (the first too) run there, the same bytes as here."""
    from distributed import LocalCluster

    monkeypatch.setattr(pooled, "JET_BLOCK", 300)
    pts = samples(1e-3)
    here = jet_map([pts], GX, GY, (1e-3, 1e-3))
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cl:
        there = jet_map([pts], GX, GY, (1e-3, 1e-3), scheduler=cl.scheduler_address)
    assert same(here.K, there.K) and same(here.E, there.E)


def test_with_another_thread_running_the_workers_fork_from_a_fresh_server(monkeypatch):
    """A fork copies only the forking thread, and a lock another thread holds would stay locked in the
    child: with a second thread alive the pool forks from a forkserver, and the jobs still run there."""
    import threading

    monkeypatch.setattr(parallel, "POOL_PAYS_S", 0.0)
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert parallel._context().get_start_method() == "forkserver"
        got = run_blocks(job, [1, 2, 3, 4], 5, workers=2)
    finally:
        stop.set()
        other.join()
    assert [d.value for d in got] == [5, 10, 15, 20] and all(d.elsewhere for d in got[1:])


def test_passes_on_the_local_pool_fail_the_map_in_the_engines_words(golden_copy, tmp_path, monkeypatch):
    """On local workers the passes run on the forked pool, the loaded library inherited; a pass that fails
    there fails the map in one line naming the pass, its head and its side, as on the engine."""
    import re

    from geoswarm.codegen.errors import SimulationError
    from geoswarm.runtime.maps import MapConfig, Region, curvature_map
    from geoswarm.runtime.maps import map as mapmod

    def leaves(lib, config):
        raise SimulationError("agent 3 left the domain at t = 0.5")

    monkeypatch.setattr(mapmod, "run_pass", leaves)
    monkeypatch.setattr(parallel, "POOL_PAYS_S", 0.0)
    cfg = MapConfig(region=Region(-1, 1, -1, 1), params=[2.0], followers=10, d=0.1, ts=0.1, grid=20, passes=2)
    s = curvature_map(golden_copy("sincos"), cfg, tmp_path / "m", workers=2, progress=False)
    assert s.status == "failed" and re.match(r"pass 0 \(head [-0-9.e, ]+, (left|right)\): agent 3 left", s.error)


def test_on_busy_cores_the_jobs_run_here_with_one_note(monkeypatch, capsys):
    """Linux shares the CPU between sessions: on cores busy with other work, workers get no more CPU than
    this process, so the jobs stay here, with one note naming the load."""
    import os

    monkeypatch.setattr(parallel, "BUSY_LOAD", 1.0)
    monkeypatch.setattr(parallel, "POOL_PAYS_S", 0.0)
    cores = engine.usable_cores()
    monkeypatch.setattr(os, "getloadavg", lambda: (cores + 1.5, 0.0, 0.0))
    got = run_blocks(job, [1, 2, 3], 2, workers=2, what="the test's jobs")
    assert [d.value for d in got] == [2, 4, 6] and not any(d.elsewhere for d in got)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"the test's jobs: the {cores} core(s) are busy (load {cores + 1.5:.1f})" in err
    monkeypatch.setattr(os, "getloadavg", lambda: (cores + 0.5, 0.0, 0.0))  # this process's own 1 aside
    assert all(d.elsewhere for d in run_blocks(job, [1, 2, 3], 2, workers=2)[1:])
