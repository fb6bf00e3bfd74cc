"""cloud2ifc-run: exit codes, messages that name the file, outputs written whole or not at all."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cloud2ifc.engine import cli
from cloud2ifc.engine.model import PointCloud, write_atomically
from cloud2ifc.engine.outputs import check_outputs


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
    peaks = data["summary"]["peak_memory_mb"]
    assert list(peaks) == list(pipeline.STAGES) and all(later >= earlier for earlier, later
                                                        in zip(peaks.values(), list(peaks.values())[1:]))
    # a scan larger than io.thin_above_points is thinned while read: the report still says what the
    # file held, and what was kept
    params = tmp_path / "thin.toml"
    params.write_text("[io]\nthin_above_points = 5000\nthin_voxel_m = 0.05\n")
    assert cli.main([str(scan), "--params", str(params), "--report", str(report), "--quiet"]) == 0
    thinned = json.loads(report.read_text())["summary"]
    assert thinned["points_read"] == 20000
    assert 0 < thinned["points_after_reading"] < 20000


# -- output paths: checked before any work, never an input, another output or a device ---------------
@pytest.fixture
def no_run(monkeypatch):
    """The pipeline must not start: every refusal below comes from the path checks."""
    from cloud2ifc.engine import pipeline

    def must_not_run(*args, **kwargs):
        raise AssertionError("the pipeline ran before the output paths were checked")
    monkeypatch.setattr(pipeline, "run", must_not_run)


def _refused(capsys, argv, *words):
    started = time.perf_counter()
    assert cli.main(argv) == 2
    assert time.perf_counter() - started < 1.0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("cloud2ifc-run: ") and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def scan(tmp_path):
    path = tmp_path / "scan.las"
    path.write_bytes(b"LASF not really a scan")
    return path


def test_report_onto_the_input_is_refused(tmp_path, scan, capsys, no_run):
    before = scan.read_bytes()
    _refused(capsys, [str(scan), "-o", str(tmp_path / "o.ifc"), "--report", str(scan)], str(scan), "input")
    assert scan.read_bytes() == before


def test_the_params_file_is_an_input_too(tmp_path, scan, capsys, no_run):
    params = tmp_path / "p.json"
    params.write_text("[walls]\n")
    _refused(capsys, [str(scan), "--params", str(params), "--report", str(params)], "input")
    assert params.read_text() == "[walls]\n"


def test_an_input_named_like_the_output_is_refused(tmp_path, capsys, no_run):
    same = tmp_path / "same.ifc"
    same.write_bytes(b"ply\n...")
    _refused(capsys, [str(same), "-o", str(same)], "input")
    assert same.read_bytes() == b"ply\n..."
    link = tmp_path / "other-name.ifc"   # another spelling of the same file: a hard link
    os.link(same, link)
    _refused(capsys, [str(same), "-o", str(link)], "input")


def test_the_same_path_for_two_outputs_is_refused(tmp_path, scan, capsys, no_run):
    out = tmp_path / "x.ifc"
    _refused(capsys, [str(scan), "-o", str(out), "--report", str(out)], "same file")


def test_wrong_extensions_are_refused(tmp_path, scan, capsys, no_run):
    _refused(capsys, [str(scan), "--report", str(tmp_path / "r.txt")], "r.txt", ".json")
    _refused(capsys, [str(scan), "-o", str(tmp_path / "o.json")], "o.json", ".ifc")


def test_device_nodes_and_fifos_are_refused(tmp_path, scan, capsys, no_run):
    device = tmp_path / "dev.json"
    os.symlink("/dev/null", device)
    _refused(capsys, [str(scan), "--report", str(device)], "character device")
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    _refused(capsys, [str(scan), "--report", str(fifo)], "FIFO")
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


def test_a_folder_a_missing_folder_and_a_virtual_file_system_are_refused(tmp_path, scan, capsys, no_run):
    folder = tmp_path / "looks-like.ifc"
    folder.mkdir()
    _refused(capsys, [str(scan), "-o", str(folder)], "folder")
    _refused(capsys, [str(scan), "--report", str(tmp_path / "missing" / "r.json")], "does not exist")
    _refused(capsys, [str(scan), "-o", "/proc/o.ifc"], "/proc/o.ifc", "cannot write")


def test_a_read_only_output_is_refused(tmp_path, scan, capsys, no_run):
    out = tmp_path / "o.ifc"
    out.write_text("keep me")
    out.chmod(0o444)
    _refused(capsys, [str(scan), "-o", str(out)], "read-only")
    assert out.read_text() == "keep me"


def test_a_long_file_name_still_gets_its_temporary_name(tmp_path, scan, capsys, no_run):
    too_long = tmp_path / ("x" * 252 + ".ifc")
    _refused(capsys, [str(scan), "-o", str(too_long)], "255")
    legal = tmp_path / ("y" * 240 + ".ifc")        # 244 characters: legal, its temporary name too
    assert check_outputs({"-o": str(legal)}, [], cli.OUTPUT_EXTENSIONS)[0] == {"-o": str(legal)}
    write_atomically(legal, "data")
    assert legal.read_text() == "data"
    assert {p.name for p in tmp_path.iterdir()} == {scan.name, legal.name}


def test_a_symlink_output_writes_to_its_target_and_says_so(tmp_path, monkeypatch, capsys):
    target = tmp_path / "real" / "r.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "r.json"
    os.symlink(target, link)
    _fake_run(monkeypatch)
    assert cli.main(["--demo", "--report", str(link), "--quiet"]) == 0
    assert os.path.islink(link) and json.loads(target.read_text())["summary"]["points_after_reading"] == 3
    assert f"writing to its target {target}" in capsys.readouterr().err


def _fake_run(monkeypatch):
    """pipeline.run returns a tiny state at once: the tests below are about writing the outputs."""
    from cloud2ifc.engine import pipeline

    def fake(source=None, params=None, progress=None, cancel=None, *, state=None, **kwargs):
        state = state or pipeline.PipelineState(sources=["scan.las"])
        state.products["cloud"] = state.products["points"] = PointCloud(np.eye(3))
        return state
    monkeypatch.setattr(pipeline, "run", fake)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_during_the_write_leave_no_temporary_file(tmp_path, monkeypatch, capsys, signum):
    class Signalling(str):
        def encode(self, *args):
            os.kill(os.getpid(), signum)
            time.sleep(0.5)   # the handler runs here
            raise AssertionError("the signal was not delivered")
    _fake_run(monkeypatch)
    monkeypatch.setattr(cli.json, "dumps", lambda *args, **kwargs: Signalling("{}"))
    assert cli.main(["--demo", "--report", str(tmp_path / "r.json"), "--quiet"]) == 128 + signum
    assert list(tmp_path.iterdir()) == []
    assert signal.Signals(signum).name in capsys.readouterr().err
    assert signal.getsignal(signum) is not cli._terminate_like_interrupt   # handlers restored


def test_an_os_error_while_writing_is_one_line_and_exit_2(tmp_path, monkeypatch, capsys):
    from cloud2ifc.engine import model
    _fake_run(monkeypatch)

    def disk_full(path, data):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(model, "write_atomically", disk_full)
    assert cli.main(["--demo", "--report", str(tmp_path / "r.json"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"cloud2ifc-run: {tmp_path / 'r.json'}: cannot write: No space left on device"


# -- params ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, words", [
    ("[plan]\ncell_m = nan\n", ["plan.cell_m", "nan", "finite"]),
    ("[slabs]\nz_bin_m = nan\n", ["slabs.z_bin_m", "finite"]),
    ("[elevation]\ncell_m = nan\n", ["elevation.cell_m", "finite"]),
    ("[project]\nsite_elevation_m = inf\n", ["project.site_elevation_m", "inf", "finite"]),
    ("[preprocess]\nvoxel_m = nan\n", ["preprocess.voxel_m", "finite"]),
    ("[io]\njobs = nan\n", ["io.jobs", "finite"]),
    ("[storeys]\nmin_height_m = 6.0\nmax_height_m = 3.0\n", ["storeys.min_height_m = 6.0", "storeys.max_height_m = 3.0"]),
    ("[walls]\nmin_thickness_m = 0.5\nmax_thickness_m = 0.2\n", ["walls.min_thickness_m", "walls.max_thickness_m"]),
    ("[preprocess]\nvoxel_m = 1e-12\n", ["preprocess.voxel_m", "1e-12"]),
])
def test_bad_param_values_exit_2_with_key_value_and_reason(tmp_path, capsys, no_run, text, words):
    params = tmp_path / "p.toml"
    params.write_text(text)
    _refused(capsys, ["--demo", "-o", str(tmp_path / "o.ifc"), "--params", str(params)], str(params), *words)


def test_params_naming_a_folder_or_a_non_utf8_file_exit_2(tmp_path, capsys, no_run):
    _refused(capsys, ["--demo", "-o", str(tmp_path / "o.ifc"), "--params", str(tmp_path)], "folder")
    latin1 = tmp_path / "p.toml"
    latin1.write_bytes("[project]\nproject_name = \"Müller\"\n".encode("latin-1"))
    _refused(capsys, ["--demo", "-o", str(tmp_path / "o.ifc"), "--params", str(latin1)], "UTF-8")


def test_a_unit_scale_too_large_for_the_cloud_s_grids_exits_2_after_reading(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[io]\nunit_scale = 1e6\n")
    result = run_cli("--demo", "-o", str(tmp_path / "o.ifc"), "--params", str(params), "--quiet")
    assert result.returncode == 2, result.stderr
    # the first grid too fine for a cloud 1e6 times too large: a voxel (checked on the cloud as read)
    assert "voxel_m" in result.stderr and "io.unit_scale" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "o.ifc").exists()
