"""A non-editable install deploys: the URDFs ship as package data and nothing reads the checkout."""

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SOURCES = ("pyproject.toml", "README.md", "policy", "turtlebot_sim")


def _run(*cmd, **kw):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} failed:\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    return r.stdout


@pytest.mark.slow
def test_deploy_from_an_installed_wheel(tmp_path):
    pytest.importorskip("setuptools")  # the wheel is built offline, without build isolation
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:  # build from a copy, so no build/ or egg-info lands in the checkout
        if (REPO / name).is_dir():
            shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(REPO / name, src / name)
    _run(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", tmp_path / "dist", src)
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", venv)
    py = venv / "bin" / "python"
    site = Path(_run(py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])").strip())
    # Dependencies from this environment. A path line in a .pth runs none of that folder's own .pth
    # hooks, so its editable install of st2orl stays invisible.
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "st2orl_deps.pth").write_text("\n".join(sorted(deps)) + "\n")
    wheel = next((tmp_path / "dist").glob("st2orl-*.whl"))
    _run(
        sys.executable,
        "-m",
        "pip",
        "--python",
        py,
        "install",
        "-q",
        "--no-deps",
        "--no-index",
        "--disable-pip-version-check",
        wheel,
    )

    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = _run(
        py,
        "-c",
        "import policy, turtlebot_sim.bodies as b; print(policy.__file__, b.WAFFLE_URDF, b.PEDESTRIAN_URDF)",
        cwd=tmp_path,
        env=env,
    ).split()
    assert all(Path(f).is_relative_to(site) and Path(f).is_file() for f in where), where
    out = _run(
        venv / "bin" / "st2orl",
        "deploy",
        "--policy",
        "orca",
        "--scenario",
        "simple",
        "--episodes",
        "1",
        cwd=tmp_path,
        env=env,
    )
    assert "pybullet+truth" in out
