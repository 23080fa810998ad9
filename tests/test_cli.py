"""The user-facing commands that other tests reach only through their library functions."""

from __future__ import annotations

import json

import pytest

from graphcal.cli import main


def test_info_summarises_the_bundled_dataset(capsys):
    assert main(["info", "irb140_table52"]) == 0
    out = capsys.readouterr().out
    assert "poses      400" in out and "fixture 0 (sphere): 400 poses" in out
    assert "rod length 0.245000 m (known)" in out
    assert "q5:" in out and "fixed      alpha6, d1, d3, d5" in out


def test_sensitivity_command_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "sens.json"
    assert main(["sensitivity", "irb140_table52", "--parameters", "d1,d3", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count("[[Sensitivity]]") == 2
    data = json.loads(out.read_text())
    assert [d["parameter"] for d in data["tables"]] == ["d1", "d3"]
    assert data["provenance"]["command"].startswith("graphcal sensitivity irb140_table52")


def test_socket_sigma_flag_rejects_bad_values_in_one_line(capsys):
    for bad, why in (("-1e-4", "must be zero or positive"), ("abc", "numbers"), ("nan", "finite")):
        with pytest.raises(SystemExit) as exc:
            main(["solve", "irb140_table52", f"--socket-sigma={bad}"])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("graphcal: error: graphcal solve: argument --socket-sigma") and why in err
        assert err.count("\n") == 1


def test_progress_only_when_asked_for_or_on_a_terminal(capsys, monkeypatch, tmp_path):
    """Long commands show progress on stderr; not when stderr is not a terminal, unless GRAPHCAL_PROGRESS=1."""
    monkeypatch.delenv("GRAPHCAL_PROGRESS", raising=False)
    assert main(["solve", "irb140_table52"]) == 0
    assert capsys.readouterr().err == ""  # pytest's stderr is no terminal
    monkeypatch.setenv("GRAPHCAL_PROGRESS", "1")
    assert main(["solve", "irb140_table52"]) == 0
    err = capsys.readouterr().err
    assert "graphcal solve irb140_table52 (400 poses)" in err and "iteration" in err, err
    assert main(["report", "irb140_table52", "--markdown", str(tmp_path / "r.md")]) == 0
    assert "graphcal report irb140_table52" in capsys.readouterr().err


def test_the_command_line_runs_every_blas_on_one_thread():
    """graphcal's BLAS calls are small: the command line asks every OpenBLAS (numpy's, scipy's) for one thread."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    code = ("import graphcal.cli, numpy, scipy.linalg, threadpoolctl, json; "
            "print(json.dumps([(i['internal_api'], i['num_threads']) for i in threadpoolctl.threadpool_info() "
            "if i['user_api'] == 'blas']))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    blas = json.loads(out)
    assert blas and all(threads == 1 for _, threads in blas), blas
