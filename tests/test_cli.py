"""cloud2ifc-run: exit codes, messages that name the file, outputs written whole or not at all."""
import json
import subprocess
import sys

import numpy as np
import pytest

from cloud2ifc.engine import cli
from cloud2ifc.engine.model import PointCloud


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "cloud2ifc.engine.cli", *args], capture_output=True, text=True, timeout=300)


def test_missing_file_exits_2_naming_the_file(tmp_path):
    missing = tmp_path / "nope.laz"
    result = run_cli(str(missing), "-o", str(tmp_path / "out.ifc"))
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("cloud2ifc-run:")]
    assert len(errors) == 1 and "nope.laz" in errors[0] and "not found" in errors[0]
    assert not (tmp_path / "out.ifc").exists()


def test_unknown_format_exits_2(tmp_path):
    bad = tmp_path / "scan.xyz"
    bad.write_bytes(bytes(range(256)) * 40)
    result = run_cli(str(bad), "-o", str(tmp_path / "out.ifc"))
    assert result.returncode == 2, result.stderr
    assert "scan.xyz" in result.stderr
    assert list(tmp_path.iterdir()) == [bad]


def test_bad_params_exit_2_naming_the_key(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[walls]\nmin_length_m = -1\n")
    result = run_cli("--demo", "-o", str(tmp_path / "out.ifc"), "--params", str(params))
    assert result.returncode == 2
    assert "walls.min_length_m" in result.stderr


def test_bad_jobs_exit_2_naming_the_option(tmp_path):
    result = run_cli("--demo", "-o", str(tmp_path / "out.ifc"), "--jobs", "-1")
    assert result.returncode == 2
    assert "--jobs" in result.stderr and "io.jobs" in result.stderr
    assert not (tmp_path / "out.ifc").exists()


def test_no_input_or_no_output_exit_2(tmp_path):
    assert run_cli("-o", str(tmp_path / "x.ifc")).returncode == 2
    assert run_cli("--demo").returncode == 2


def test_internal_error_exits_1(monkeypatch, tmp_path, capsys):
    from cloud2ifc.engine import pipeline

    def explode(*args, **kwargs):
        raise RuntimeError("boom")
    monkeypatch.setattr(pipeline, "run", explode)
    assert cli.main(["--demo", "--report", str(tmp_path / "r.json")]) == 1
    assert "internal error" in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()


def test_report_summarises_the_run(tmp_path, monkeypatch):
    from cloud2ifc.engine import pipeline
    from cloud2ifc.engine.io import write_las
    rng = np.random.default_rng(0)
    # a closed 6 x 4 x 2.7 m room: 20 000 points on its floor, ceiling and four walls (face 0-5)
    face, u, v = rng.integers(0, 6, 20000), rng.uniform(0, 1, 20000), rng.uniform(0, 1, 20000)
    x = np.select([face == 2, face == 3, face < 2], [0.0, 6.0, 6 * u], 6 * u)
    y = np.select([face == 4, face == 5, face < 2], [0.0, 4.0, 4 * v], 4 * u)
    z = np.select([face == 0, face == 1], [0.0, 2.7], 2.7 * v)
    cloud = PointCloud(np.column_stack([x, y, z]), origin=[512000.0, 5412000.0, 250.0])
    scan = tmp_path / "box.las"
    write_las(str(scan), cloud)
    report = tmp_path / "r.json"
    assert cli.main([str(scan), "--report", str(report), "--quiet"]) == 0
    data = json.loads(report.read_text())
    assert data["building"]["origin"][:2] == pytest.approx([512000.0, 5412000.0], abs=10.0)
    assert set(data["summary"]["timings_s"]) == set(pipeline.STAGES)
    assert data["summary"]["points_read"] == 20000
    assert 0 < data["summary"]["points_after_preprocessing"] <= 20000
