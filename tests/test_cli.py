"""The command line and the demo, end to end."""

import subprocess
import sys

import numpy as np

import granular as gr
from granular import cli


def test_demo_writes_both_files(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path / "demo"), "--no-progress"]) == 0
    png = tmp_path / "demo" / "side_view.png"
    parquet = tmp_path / "demo" / "snapshot.parquet"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    snap = gr.Snapshot.read_parquet(parquet)
    assert snap.n == 960 and snap.angular_velocities is not None
    assert snap.cycles == 10.0 or abs(snap.cycles - 10.0) < 1e-9
    assert np.all(snap.positions[:, 2] - snap.radii >= snap.plate_height - 1e-9)
    out = capsys.readouterr().out
    for word in ("events", "pair_collisions", "events per second", "kinetic energy", "largest overlap"):
        assert word in out


def test_python_m_granular_demo(tmp_path):
    result = subprocess.run([sys.executable, "-m", "granular", "demo", "--out", str(tmp_path), "--cycles", "2"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "side_view.png").exists() and (tmp_path / "snapshot.parquet").exists()


def test_help():
    result = subprocess.run([sys.executable, "-m", "granular", "--help"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "demo" in result.stdout
    result = subprocess.run([sys.executable, "-m", "granular", "demo", "--help"], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0 and "--out" in result.stdout


def test_no_command_prints_help(capsys):
    assert cli.main([]) == 2
    assert "demo" in capsys.readouterr().err


def test_bad_demo_parameter_is_a_message(tmp_path, capsys):
    assert cli.main(["demo", "--out", str(tmp_path), "--gamma", "-1", "--no-progress"]) == 2
    assert "gamma = -1" in capsys.readouterr().err
