"""The tune command: a gain search on a Monte Carlo set, written as a controller params file
that the controller node loads as it is."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml

from nodes_support import ROOT, Listener, node_env, start_node, stop, wait_for_line
from pea_stage.params import check_all

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

NS = "/tune_stage"


def tune(*args, cwd):
    return subprocess.run([sys.executable, "-m", "pea_stage.tools.tune", *args], cwd=cwd,
                          env={**node_env(), "PYTHONPATH": str(ROOT)}, capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    """robust_ntsmc and pid_ff, each with the same tiny budget, plants and seeds."""
    out = tmp_path_factory.mktemp("tune")
    results = {}
    for law in ("robust_ntsmc", "pid_ff"):
        path = out / f"{law}.yaml"
        done = tune(law, "--plants", "2", "--budget", "3", "--evaluate", "2",
                    "--out", str(path), cwd=out)
        assert done.returncode == 0, done.stderr
        results[law] = (path, done)
    return results


@pytest.mark.parametrize("law", ["robust_ntsmc", "pid_ff"])
def test_tune_writes_a_params_file_its_record_and_the_evaluation(tuned, law):
    path, done = tuned[law]
    document = json.loads(path.with_suffix(".json").read_text())
    assert document["budget"] == 3 and len(document["trials"]) == 3
    assert document["best"]["value"] == min(t["value"] for t in document["trials"])
    assert document["best"]["value"] <= document["start"]["value"]
    parameters = yaml.safe_load(path.read_text())["/**/controller"]["ros__parameters"]
    assert parameters["law"] == law and parameters["rate_hz"] == 10000.0
    prefix = "robust" if law == "robust_ntsmc" else law
    assert parameters[prefix] == document["gains"]
    for name, value in document["best"]["searched"].items():
        assert parameters[prefix][name] == value
    flat = {k: v for k, v in parameters.items() if not isinstance(v, dict)}
    flat.update({f"{prefix}.{k}": v for k, v in parameters[prefix].items()})
    check_all("controller", flat)  # every name and value is one the node accepts
    distributions = document["evaluation"]["distributions"]
    assert set(distributions) == {f"{law} (start)", f"{law} (tuned)"}
    assert distributions[f"{law} (tuned)"]["complex"]["n"] == 2
    markdown = path.with_suffix(".md").read_text()
    assert f"{law} (start)" in markdown and f"{law} (tuned)" in markdown
    assert f"params-file {path}" in done.stdout


def test_tune_refuses_to_overwrite_without_force(tuned, tmp_path):
    path, _ = tuned["pid_ff"]
    before = path.read_text()
    again = tune("pid_ff", "--plants", "2", "--budget", "1", "--evaluate", "0",
                 "--out", str(path), cwd=tmp_path)
    assert again.returncode == 2
    assert f"{path} exists: pass --force" in again.stderr
    assert path.read_text() == before


@pytest.mark.parametrize("args, message", [
    (("ntsmc",), "invalid choice"),
    (("pid_ff", "--budget", "0"), "expected an integer >= 1"),
    (("pid_ff", "--rate", "500"), "expected one of"),
    (("pid_ff", "--stage", "no_such_stage"), "--stage"),
    (("pid_ff", "--out", "gains.txt"), "expected a .yaml file name"),
    (("pid_ff", "--workers", "2", "--dask", "tcp://127.0.0.1:1"), "not allowed with"),
])
def test_bad_arguments_exit_2_with_the_reason(args, message, tmp_path):
    done = tune(*args, "--evaluate", "0", cwd=tmp_path)
    assert done.returncode == 2, done.stdout
    assert message in done.stderr
    assert not (tmp_path / "runs").exists()


def test_the_controller_loads_the_tuned_file_as_it_is(tuned, tmp_path):
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters

    path, _ = tuned["robust_ntsmc"]
    expected = yaml.safe_load(path.read_text())["/**/controller"]["ros__parameters"]
    log = tmp_path / "controller.log"
    node = start_node("controller", "--params-file", str(path), "-r", f"__ns:={NS}", log=log)
    listener = Listener("tune_param_client")
    try:
        assert wait_for_line(log, "started", timeout=60), log.read_text()
        names = ["law", *(f"robust.{k}" for k in expected["robust"])]
        values = listener.call(GetParameters, f"{NS}/controller/get_parameters",
                               GetParameters.Request(names=names), timeout=30).values
        assert values[0].string_value == "robust_ntsmc"
        for name, value in zip(names[1:], values[1:]):
            wanted = expected["robust"][name.split(".", 1)[1]]
            if value.type == ParameterType.PARAMETER_DOUBLE:
                assert value.double_value == pytest.approx(wanted, rel=1e-15), name
            elif value.type == ParameterType.PARAMETER_INTEGER:
                assert value.integer_value == wanted, name
            elif value.type == ParameterType.PARAMETER_STRING:
                assert value.string_value == wanted, name
            else:
                assert value.bool_value == wanted, name
        assert node.poll() is None, log.read_text()
    finally:
        listener.close()
        assert stop(node) == 0, log.read_text()


@pytest.mark.parametrize("path", sorted((ROOT / "config" / "tuned").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_the_committed_tuned_files_are_valid_controller_parameters(path):
    """config/tuned holds what `tune` wrote (README): valid parameters, its record beside it."""
    parameters = yaml.safe_load(path.read_text())["/**/controller"]["ros__parameters"]
    prefix = "robust" if parameters["law"] == "robust_ntsmc" else parameters["law"]
    flat = {k: v for k, v in parameters.items() if not isinstance(v, dict)}
    flat.update({f"{prefix}.{k}": v for k, v in parameters[prefix].items()})
    check_all("controller", flat)
    record = json.loads(path.with_suffix(".json").read_text())
    assert record["law"] == parameters["law"] and record["gains"] == parameters[prefix]
    assert record["best"]["value"] <= record["start"]["value"]


def test_local_processes_and_a_dask_cluster_find_the_same_gains(tuned, tmp_path):
    """The same seeds give the same trials and file whatever runs the Monte Carlo chunks."""
    import distributed  # the optional extra: part of the test environment (requirements)

    common = ("pid_ff", "--plants", "2", "--budget", "3", "--evaluate", "2")
    local = tune(*common, "--workers", "2", "--out", str(tmp_path / "local.yaml"), cwd=tmp_path)
    assert local.returncode == 0, local.stderr
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        remote = tune(*common, "--dask", cluster.scheduler_address,
                      "--out", str(tmp_path / "dask.yaml"), cwd=tmp_path)
    assert remote.returncode == 0, remote.stderr
    in_process = json.loads(tuned["pid_ff"][0].with_suffix(".json").read_text())
    for name in ("local", "dask"):
        document = json.loads((tmp_path / f"{name}.json").read_text())
        assert document["trials"] == in_process["trials"], name
        assert document["evaluation"] == in_process["evaluation"], name
    assert "(2 worker(s))" in json.loads((tmp_path / "dask.json").read_text())["executor"]

    def body(path):  # the YAML without its comment (which names the command)
        return [line for line in path.read_text().splitlines() if not line.startswith("#")]

    assert body(tmp_path / "local.yaml") == body(tmp_path / "dask.yaml") == \
        body(tuned["pid_ff"][0])
