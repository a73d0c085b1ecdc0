"""dcomm-report's command line: one run directory, --out/--title, errors as one line with exit code 2."""

from __future__ import annotations

import json
import shutil

import pytest

from dcomm.report.cli import _parser, main

from report_synth import read_csv


def test_single_run_directory(sweeps, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(next(sweeps["levels"].glob("6_arm=m2,seed=0")), run)
    main([str(run)])
    out, err = capsys.readouterr()
    assert out == f"report written to {run / 'report' / 'report.md'}\n"
    assert "dcomm-report: found 1 runs (1 finished)" in err
    text = (run / "report" / "report.md").read_text()
    assert text.startswith("# dcomm report: run\n") and "- a single run directory (finished)" in text
    m = json.loads((run / "metrics.json").read_text())
    row = read_csv(run / "report" / "table2_cora_levels.csv")["M=2"]
    assert row["n"] == "1" and float(row["val_acc_mean"]) == m["val_acc"] and row["val_acc_ci95"] == ""
    assert float(row["test_acc_mean"]) == m["test_acc"]


def test_out_and_title(sweeps, tmp_path, capsys):
    out = tmp_path / "docs" / "results" / "grid"
    main([str(sweeps["grid"]), "--out", str(out), "--title", "Grid: capacity", "-q"])
    stdout, err = capsys.readouterr()
    assert stdout == f"report written to {out / 'report.md'}\n" and err == ""
    assert (out / "report.md").read_text().startswith("# Grid: capacity\n")
    assert not (sweeps["grid"] / "report").exists()


def test_bad_paths_are_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "afile").write_text("x")
    for path, what in ((tmp_path / "nope", "no such directory"), (tmp_path / "empty", "no runs found"),
                       (tmp_path / "afile", "not a directory")):
        with pytest.raises(SystemExit) as exc:
            main([str(path)])
        assert exc.value.code == 2
        out, err = capsys.readouterr()
        assert out == "" and len(err.splitlines()) == 1 and err.startswith(f"dcomm-report: error: {path}: {what}")
    assert not (tmp_path / "empty" / "report").exists()


def test_help_prints_a_single_percent_sign(capsys):
    _parser().print_help()
    out = capsys.readouterr().out
    assert "95% t-CI" in out and "--title" in out
