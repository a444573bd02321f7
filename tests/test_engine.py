"""The engine on its own: typed runs in, outcomes out; serially it calls the task on the loaded library."""

import os
import socket
import threading
import time

import pytest

from geoswarm.codegen.errors import InputError, SimulationError
from geoswarm.runtime import engine, load, open_folder
from geoswarm.runtime.engine import (
    Address,
    Outcome,
    Run,
    execute,
    local_workers,
    parse_scheduler,
    runs_of,
    usable_cores,
    worker_kind,
)
from geoswarm.runtime.swarm import ESTIMATORS, SwarmConfig
from geoswarm.runtime.sweep import COMMANDS, SimulateRow


def probe(lib, config):
    """A task: fails on a negative config, else returns which library it ran on."""
    if config < 0:
        raise SimulationError("negative\nsecond line")
    return (id(lib), config)


def test_a_serial_run_calls_the_task_on_the_given_library(golden_copy):
    handle = open_folder(golden_copy("sincos"))
    lib = load(handle)
    with execute(list(runs_of(handle, [1, -1, 2])), probe, workers=0, libs=[lib]) as done:
        out = {run.tag: outcome for run, outcome in done}
    assert out[0].value == (id(lib), 1) and out[2].value == (id(lib), 2)
    assert out[1] == Outcome(None, "failed", "negative", out[1].wall_s)  # a failed run is an outcome, one line
    with pytest.raises(Exception, match="workers must be at least 0"), execute([], probe, workers=-1):
        pass


def test_the_registry_gives_columns_from_the_row_types_and_runs_a_typed_config(golden_copy):
    columns = dict(COMMANDS["simulate"].columns())
    assert len(columns) == 9 * len(ESTIMATORS) + 2  # seven statistics, the median error bar, the calibration
    assert columns["jet_calibration"] == "float64" and columns["metric4_error_bar_median"] == "float64"
    assert columns["metric_median_pct"] == "float64" and columns["metric_n_kept"] == "int64"
    assert columns["conjugate_geodesics_with_zero"] == "int64" and columns["conjugate_min_s"] == "float64"
    control = dict(COMMANDS["control"].columns())
    assert control["odmd_nan_count"] == "int64" and control["odmd_fallback_fraction"] == "float64"
    handle = open_folder(golden_copy("sincos"))
    cfg = COMMANDS["simulate"].config(
        handle.manifest, {"head": [0, 0, 1, 0], "followers": 5, "d": 0.1, "ts": 0.1, "T": 1}
    )
    assert isinstance(cfg, SwarmConfig) and cfg.params == [2.0]
    with execute([Run(handle, cfg, "x")], COMMANDS["simulate"].task) as done:
        ((run, outcome),) = list(done)
    assert run.tag == "x" and isinstance(outcome.value, SimulateRow)
    assert set(COMMANDS["simulate"].values(outcome.value)) == set(columns)


# --- the engine's edges (issue 20): --scheduler parsed and reached within a timeout, the worker cap ---


@pytest.mark.parametrize(
    "text, address",
    [
        ("tcp://127.0.0.1:8786", Address("tcp", "127.0.0.1", 8786)),
        ("127.0.0.1:9000", Address("tcp", "127.0.0.1", 9000)),
        ("tls://host.example", Address("tls", "host.example", 8786)),
        ("tcp://[::1]:9", Address("tcp", "::1", 9)),
    ],
)
def test_a_scheduler_address_is_parsed_into_scheme_host_and_port(text, address):
    assert parse_scheduler(text) == address
    assert str(parse_scheduler(str(address))) == str(address)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "no host"),
        ("http://127.0.0.1:8786", "unknown scheme 'http'"),
        ("tcp://:8786", "no host"),
        ("tcp://127.0.0.1:99999", "the port must be an integer from 1 to 65535"),
        ("tcp://127.0.0.1:port", "the port must be an integer from 1 to 65535"),
        ("127.0.0.1:0", "the port must be an integer from 1 to 65535"),
        ("tcp://127.0.0.1:8786/path?x=1", "not an address"),
    ],
)
def test_a_bad_scheduler_address_is_one_line_naming_the_flag(text, fragment):
    with pytest.raises(InputError, match=fragment) as info:
        parse_scheduler(text)
    assert info.value.for_cli().startswith("--scheduler ") and "\n" not in str(info.value)


def _closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_unreachable_scheduler_is_refused_at_once(golden_copy):
    """A closed port on 127.0.0.1: refused in one line without waiting for Dask's retries."""
    handle = open_folder(golden_copy("sincos"))
    port = _closed_port()
    t0 = time.monotonic()
    refused = rf"scheduler tcp://127.0.0.1:{port}: cannot connect \(Connection refused\)"
    with (
        pytest.raises(InputError, match=refused),
        execute(list(runs_of(handle, [1])), probe, scheduler=f"127.0.0.1:{port}"),
    ):
        pass
    assert time.monotonic() - t0 < 5


@pytest.mark.slow
def test_a_listener_that_is_no_scheduler_is_refused_within_the_timeout(golden_copy):
    """A plain socket server on 127.0.0.1 that accepts and never speaks (Dask's handshake would wait for it
    for ever): refused after the connect timeout. The server closes itself."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(5)
    port = server.getsockname()[1]
    accepted = []

    def serve():
        try:
            while len(accepted) < 4:
                accepted.append(server.accept()[0])
        except OSError:
            pass
        finally:
            time.sleep(0.1)
            for conn in accepted:
                conn.close()
            server.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    handle = open_folder(golden_copy("sincos"))
    silent = rf"tcp://127.0.0.1:{port}: no Dask scheduler answered within 1 s"
    t0 = time.monotonic()
    try:
        runs = list(runs_of(handle, [1]))
        with (
            pytest.raises(InputError, match=silent),
            execute(runs, probe, scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=1),
        ):
            pass
        elapsed = time.monotonic() - t0
    finally:
        thread.join(10)  # the server closes itself within 5 s of its last accept
    assert elapsed < 10 and accepted


def test_local_workers_are_capped_at_the_usable_cores():
    cores = usable_cores()
    assert local_workers(None) == cores and local_workers(0) == cores
    assert local_workers(100000) == cores and local_workers(1) == 1


def pid_of(lib, config):
    """A task: the worker process it ran in."""
    return os.getpid()


@pytest.mark.slow
def test_a_hundred_thousand_workers_start_no_more_processes_than_cores(golden_copy, monkeypatch):
    """Processes, with the work made to pay for them: the first run is timed here, the others run on the
    LocalCluster's processes, no more of them than cores."""
    monkeypatch.setattr(engine, "CLUSTER_PAYS_S", 0.0)
    handle = open_folder(golden_copy("sincos"))
    with execute(list(runs_of(handle, range(8))), pid_of, workers=100000, kind="processes") as done:
        pids = [outcome.value for _, outcome in done]
    assert pids[0] == os.getpid()
    assert 1 <= len(set(pids[1:])) <= usable_cores() and os.getpid() not in pids[1:]


def test_threads_run_here_on_the_loaded_library_in_any_order_and_fail_alone(golden_copy):
    handle = open_folder(golden_copy("sincos"))
    lib = load(handle)
    configs = [1, -1, *range(2, 20)]
    with execute(list(runs_of(handle, configs)), probe, workers=2, libs=[lib], kind="threads") as done:
        got = {run.tag: outcome for run, outcome in done}
    assert sorted(got) == list(range(len(configs)))
    assert got[1].status == "failed" and got[1].error == "negative" and got[1].value is None
    assert all(got[i].value == (id(lib), configs[i]) for i in got if i != 1)


def test_processes_are_the_default_kind_and_the_variable_is_checked(monkeypatch):
    monkeypatch.delenv(engine.KIND_ENV, raising=False)
    assert worker_kind() == "processes" and worker_kind("threads") == "threads"
    monkeypatch.setenv(engine.KIND_ENV, "threads")
    assert worker_kind() == "threads"
    monkeypatch.setenv(engine.KIND_ENV, "fibres")
    with pytest.raises(InputError, match="GEOSWARM_WORKERS_KIND must be one of threads, processes"):
        worker_kind()


def test_too_little_work_for_a_cluster_runs_here_with_one_note(golden_copy, capsys):
    """Three runs of a probe take microseconds: no LocalCluster starts (every run is in this process)."""
    handle = open_folder(golden_copy("sincos"))
    with execute(list(runs_of(handle, range(3))), pid_of, workers=2, kind="processes") as done:
        pids = [outcome.value for _, outcome in done]
    assert pids == [os.getpid()] * 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "too little work for a local cluster" in err[0] and err[0].endswith("serially")


def test_a_caller_that_stops_early_leaves_no_thread_running(golden_copy):
    handle = open_folder(golden_copy("sincos"))
    lib = load(handle)
    with execute(list(runs_of(handle, range(50))), probe, workers=2, libs=[lib], kind="threads") as done:
        next(done)
    assert not [t for t in threading.enumerate() if t.name.startswith("geoswarm-run")]
