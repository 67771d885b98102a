"""isa-data generate: options with units, summary, exit code 2 and no file on bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import isa_data
from isa_data import ISAParams, generate, open_sample
from isa_data.cli import main

#: Run the CLI in a subprocess on the same isa_data the tests import.
ENV = {**os.environ, "PYTHONPATH": str(Path(isa_data.__file__).resolve().parents[1])}

SMALL = ["--diameter", "12", "--height", "4", "--eps", "0.5"]


def test_generate_writes_the_same_sample_as_the_api(tmp_path, capsys):
    out = tmp_path / "s.nc"
    assert main(["generate", *SMALL, "--seed", "5", "--mu", "0.7", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    for word in ("air voids", "planes", "particles", "grid", "time"):
        assert word in text
    want = generate(ISAParams(diameter=12, height=4, eps=0.5, mu=0.7), seed=5)
    assert open_sample(out).identical(want)


def test_params_file_and_overrides(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(ISAParams(diameter=12, height=4, eps=0.5, mu=0.5).to_toml())
    out = tmp_path / "s.nc"
    assert (
        main(
            [
                "generate",
                "--params",
                str(f),
                "--mu",
                "0.6",
                "--schedule",
                "0.4:30,0:60",
                "-q",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    p = ISAParams.from_json(open_sample(out).attrs["isa_params"])
    assert (p.mu, p.diameter, p.schedule) == (0.6, 12.0, ((0.4, 30), (0.0, 60)))


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--mu", "1.5"], "mu = 1.5 is out of range"),
        (["--mu", "x"], "invalid float value"),
        (["--schedule", "abc"], "--schedule 'abc' is not valid"),
        (["--params", "missing.toml"], "cannot read parameter file"),
        (["--eps", "0.0001"], "GiB, but only"),
    ],
)
def test_bad_input_exit_2_one_line_no_file(tmp_path, args, words):
    out = tmp_path / "s.nc"
    proc = subprocess.run(
        [sys.executable, "-m", "isa_data", "generate", *SMALL, *args, "-o", str(out)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=ENV,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_help_gives_units():
    proc = subprocess.run(
        [sys.executable, "-m", "isa_data", "generate", "--help"],
        capture_output=True,
        text=True,
        env=ENV,
    )
    assert proc.returncode == 0
    for name in ISAParams.field_names():
        assert f"--{name.replace('_', '-')}" in proc.stdout
    assert "mm" in proc.stdout
