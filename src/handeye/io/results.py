"""Reading a result file back: the JSON (or YAML) that ``handeye calibrate -o`` writes
(docs/formats.md), as the dict of the contract, for :func:`handeye.compare` and ``handeye
batch``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from handeye.errors import InputError
from handeye.io.formats import _read_text, _strict_yaml_loader, require_yaml, strict_json

__all__ = ["read_result"]


def read_result(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The result in ``path`` (``.json``, ``.yaml``/``.yml``; JSON otherwise).

    Raises
    ------
    InputError
        For a missing or unreadable file, invalid JSON/YAML (with the line), or a document that
        is not a handeye result (no ``setup``, ``X.matrix`` and ``Y.matrix``).
    """
    source = os.fspath(path)
    text = _read_text(Path(path), source)
    if Path(source).suffix.lower() in (".yaml", ".yml"):
        yaml = require_yaml("reading a yaml result")
        try:
            document = yaml.load(text, Loader=_strict_yaml_loader(yaml, source))
        except yaml.YAMLError as exc:
            raise InputError(f"{source}: not valid YAML: {exc}") from None
    else:
        document = strict_json(text, source, "a result")
    if not isinstance(document, dict):
        raise InputError(f"{source}: not a handeye result (a {type(document).__name__})")
    missing = [
        key
        for key, ok in (
            ("setup", "setup" in document),
            ("X.matrix", isinstance(document.get("X"), dict) and "matrix" in document["X"]),
            ("Y.matrix", isinstance(document.get("Y"), dict) and "matrix" in document["Y"]),
        )
        if not ok
    ]
    if missing:
        raise InputError(f"{source}: not a handeye result (no {', '.join(missing)})")
    return document
