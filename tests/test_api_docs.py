"""docs/api.md runs as written, top to bottom, in an empty folder (the notebook user's walk-through)."""

from __future__ import annotations

import re

import pytest

import fixturegen
from conftest import ROOT

API_DOC = ROOT / "docs" / "api.md"


def test_the_api_walkthrough_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    blocks = re.findall(r"^```python\n(.*?)^```", API_DOC.read_text(), flags=re.MULTILINE | re.DOTALL)
    assert len(blocks) >= 5
    for block in blocks:
        exec(compile(block, str(API_DOC), "exec"), namespace)
    assert (tmp_path / "lab" / "cal" / "calibration.json").is_file()


def test_every_public_name_is_listed_documented_and_importable():
    documented = API_DOC.read_text()
    for name in fixturegen.__all__:
        value = getattr(fixturegen, name)
        if callable(value) and not isinstance(value, type) and name != "__version__":
            assert value.__doc__, f"fixturegen.{name} has no docstring"
    for name in ("load", "derive", "verify", "evaluate", "simulate", "read_recording", "recording_from_arrays",
                 "calibrate", "apply", "load_calibration", "write_calibration", "init_workspace"):
        assert name in fixturegen.__all__ and f"fg.{name}(" in documented, name
    with pytest.raises(AttributeError):
        fixturegen.not_a_function  # noqa: B018
