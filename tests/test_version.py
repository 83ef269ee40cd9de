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


def test_no_module_imports_the_package_for_its_version():
    import ast

    root = Path(handeye.__file__).parent
    # the command line is the top edge: it may import the package; nothing below it does
    for path in (p for p in root.rglob("*.py") if "cli" not in p.relative_to(root).parts):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module == "handeye":
                names = {alias.name for alias in node.names}
                assert "__version__" not in names, f"{path.name} imports handeye.__version__"
