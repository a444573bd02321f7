"""The engine on its own: typed runs in, outcomes out; serially it calls the task on the loaded library."""

import pytest

from geoswarm.codegen.errors import SimulationError
from geoswarm.runtime import load, open_folder
from geoswarm.runtime.engine import Outcome, Run, execute, runs_of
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
    assert len(columns) == 7 * len(ESTIMATORS) + 2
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
