"""The scenario files ship with the package: a built wheel carries every one of them, and the
CLI installed from it lists and runs them from an empty working directory."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from setuptools import find_packages

ROOT = Path(__file__).resolve().parents[1]


def test_package_list_names_every_subpackage():
    declared = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    on_disk = set(find_packages(str(ROOT), include=["drake_pio", "drake_pio.*"]))
    diagrams = {"drake_pio.diagrams"} | {
        "drake_pio.diagrams." + ".".join(p.relative_to(ROOT / "diagrams").parts)
        for p in (ROOT / "diagrams").rglob("*") if p.is_dir() and p.name != "__pycache__"}
    assert declared == on_disk | diagrams, (
        f"pyproject.toml [tool.setuptools] packages: missing {sorted(on_disk | diagrams - declared)}, "
        f"extra {sorted(declared - on_disk - diagrams)}")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)],
                   check=True, capture_output=True, timeout=600)
    (whl,) = out.glob("drake_pio-*.whl")
    return whl


def test_wheel_carries_every_scenario_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {"drake_pio/diagrams/" + p.relative_to(ROOT / "diagrams").as_posix()
                for p in (ROOT / "diagrams").rglob("*.yaml")}
    assert len(expected) >= 20
    assert expected <= names, f"missing from the wheel: {sorted(expected - names)}"


def test_installed_wheel_lists_and_runs_from_an_empty_directory(wheel, tmp_path):
    target, cwd = tmp_path / "site", tmp_path / "empty"
    cwd.mkdir()
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                    str(wheel)], check=True, capture_output=True, timeout=600)
    env = dict(os.environ, PYTHONPATH=str(target))
    env.pop("DRAKE_PIO_DIAGRAMS", None)

    def cli(*args):
        return subprocess.run([sys.executable, "-c",
                               "import sys, drake_pio, drake_pio.cli as c; print(drake_pio.__file__); "
                               "sys.exit(c.main(sys.argv[1:]))", *args],
                              cwd=cwd, env=env, capture_output=True, text=True, timeout=600)

    listed = cli("list")
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.splitlines()[0].startswith(str(target)), "drake_pio not loaded from the wheel"
    for p in (ROOT / "diagrams").glob("*.yaml"):
        assert p.stem in listed.stdout, f"drake-pio list from the wheel does not show {p.stem}"
    ran = cli("run", "demo_pi_observer", "--out", str(cwd / "out"))
    assert ran.returncode == 0, ran.stderr
    assert any((cwd / "out").rglob("*.png")), "the run wrote no figure"
