"""A pipeline's CLI module (pipelines/<name>.py), loaded once a test process, for tests that call its functions or
its main() in-process: no interpreter and torch start per case."""

import importlib.util
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
_LOADED: dict[str, ModuleType] = {}


def pipeline(name: str) -> ModuleType:
    """pipelines/<name>.py as a module (e.g. "train", "evaluate", "train_rl")."""
    if name not in _LOADED:
        spec = importlib.util.spec_from_file_location(f"pipeline_{name}", ROOT / "pipelines" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        _LOADED[name] = module
    return _LOADED[name]
