"""graphcal batch --scheduler tls://: a Dask cluster that encrypts and checks certificates, with real ones."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from graphcal.batch.options import BatchOptions
from graphcal.batch.runner import run_batch
from graphcal.errors import GraphcalError
from graphcal.simulation.shadow import SimulationSpec, simulate

from .helpers import one_line_error

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def certificates(tmp_path_factory) -> Path:
    """A CA and one certificate it signed (scheduler, worker and client share it), EC keys, made by openssl."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    root = tmp_path_factory.mktemp("tls")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]
    for argv in (["req", "-x509", *ec, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=test-ca"],
                 ["req", *ec, "-keyout", "node.key", "-out", "node.csr", "-subj", "/CN=localhost"],
                 ["x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                  "-out", "node.pem", "-days", "2"]):
        subprocess.run(["openssl", *argv], cwd=root, check=True, capture_output=True, timeout=60)
    return root


@pytest.fixture(scope="module")
def tls_cluster(certificates):
    from distributed.security import Security

    files = {"tls_ca_file": str(certificates / "ca.pem")}
    for role in ("scheduler", "worker", "client"):
        files[f"tls_{role}_cert"] = str(certificates / "node.pem")
        files[f"tls_{role}_key"] = str(certificates / "node.key")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tls",
                                  host="127.0.0.1", security=Security(require_encryption=True, **files),
                                  dashboard_address=None) as cluster:
        yield cluster


def test_a_batch_runs_on_a_tls_scheduler_with_certificates(certificates, tls_cluster, tmp_path):
    simulate(SimulationSpec(n_poses=80, seed=3)).write(tmp_path / "robot0")
    address = tls_cluster.scheduler_address
    assert address.startswith("tls://")
    options = BatchOptions(scheduler=address, tls_ca_file=str(certificates / "ca.pem"),
                           tls_cert=str(certificates / "node.pem"), tls_key=str(certificates / "node.key"))
    batch = run_batch([str(tmp_path / "robot0")], tmp_path / "out", options)
    assert batch.exit_code == 0 and batch.runner == f"dask distributed ({address})"
    assert json.loads((tmp_path / "out" / "robot0.json").read_text())["status"] == "converged"
    with pytest.raises(GraphcalError, match="cannot connect .*needs certificates"):  # none given: one line
        run_batch([str(tmp_path / "robot0")], tmp_path / "out2", BatchOptions(scheduler=address))


def test_tls_files_are_checked_before_any_work(certificates, tmp_path, capsys):
    ca = certificates / "ca.pem"
    one_line_error(capsys, ["batch", "ds", "--out", tmp_path / "out", "--scheduler", "tcp://127.0.0.1:1",
                            "--tls-ca-file", ca], "tls_ca_file", "tls:// scheduler")
    one_line_error(capsys, ["batch", "ds", "--out", tmp_path / "out", "--scheduler", "tls://127.0.0.1:1",
                            "--tls-ca-file", tmp_path / "missing.pem"], "missing.pem: file not found")
    one_line_error(capsys, ["batch", "ds", "--out", tmp_path / "out", "--scheduler", "tls://127.0.0.1:1",
                            "--tls-cert", certificates / "node.pem"], "tls_ca_file", "CA certificate")
    assert not (tmp_path / "out").exists()
