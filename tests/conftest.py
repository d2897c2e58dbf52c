"""Suite-wide test fixtures."""

import os

import pytest

# Importing opensim 4.6 rewrites LD_LIBRARY_PATH, PATH and SIMBODY_HOME of the importing process;
# a child process started afterwards (an `exo` command, a node) can then no longer load rclpy.
# Whatever a test imports, the next test's children see the environment the session began with.
_LOADER_KEYS = ("LD_LIBRARY_PATH", "PATH", "SIMBODY_HOME")


@pytest.fixture(autouse=True)
def _keep_the_loader_environment():
    saved = {key: os.environ.get(key) for key in _LOADER_KEYS}
    yield
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
