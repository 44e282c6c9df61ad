"""scripts/quality_matrix.py loaded as a module, for its tests."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "quality_matrix.py"


def load_quality_matrix() -> ModuleType:
    spec = importlib.util.spec_from_file_location("quality_matrix", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["quality_matrix"] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module
