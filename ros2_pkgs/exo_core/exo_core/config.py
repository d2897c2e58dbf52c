"""The one place where the suite's YAML configuration is found and parsed.

Files live in the repository's `config/` folder (installed as `share/exo_core/config` by a
colcon build); `EXO_CONFIG_DIR` overrides the location. Modules turn the mapping they get into
their own typed, frozen settings; this module only finds, parses and checks the file.
"""

import copy
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml


class ConfigError(ValueError):
    """A configuration file is missing, unreadable, or lacks a required key."""

    def __init__(self, path: Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem


def config_dir() -> Path:
    """The folder holding the suite's YAML files."""
    override = os.environ.get("EXO_CONFIG_DIR")
    if override:
        return Path(override)
    repo_config = Path(__file__).resolve().parents[3] / "config"
    if repo_config.is_dir():
        return repo_config
    from importlib.resources import files  # a colcon install: share/exo_core/config

    return Path(str(files("exo_core"))).parents[3] / "share" / "exo_core" / "config"


@lru_cache(maxsize=None)
def _load_cached(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(path, "file not found") from None
    except yaml.YAMLError as err:
        raise ConfigError(path, f"not valid YAML ({err})") from None
    if not isinstance(data, dict):
        raise ConfigError(path, "top level is not a mapping")
    return data


def load(name: str, required: tuple[str, ...] = ()) -> dict[str, Any]:
    """Parsed `config/<name>.yaml`; raises ConfigError if any `required` key is absent."""
    path = config_dir() / f"{name}.yaml"
    data = _load_cached(path)
    missing = [key for key in required if key not in data]
    if missing:
        raise ConfigError(path, f"missing key(s): {', '.join(missing)}")
    return copy.deepcopy(data)  # callers may edit their copy; the cache stays clean
