"""The version: one value in the package (``handeye._version``) and pyproject.toml agree."""

import re
from pathlib import Path

import handeye
from handeye._version import __version__


def test_package_and_pyproject_versions_agree():
    text = (Path(__file__).parents[1] / "pyproject.toml").read_text(encoding="utf-8")
    declared = re.search(r'^version = "([^"]+)"', text, re.MULTILINE)
    assert declared is not None
    assert handeye.__version__ == __version__ == declared.group(1)
    assert handeye.Calibration.__module__ == "handeye.result"
