import subprocess
import sys


def test_gcs_help_runs() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "--help"], capture_output=True, text=True, check=True
    )
    assert "plan" in out.stdout


def test_bad_subcommand_exits_2_with_one_line() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "fly-to-the-moon"], capture_output=True, text=True
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
