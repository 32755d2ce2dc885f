"""Shared fixtures: one small phantom case (as the CLI tests use) per session."""
import os

import pytest

import spinereg


@pytest.fixture(scope="session")
def work(tmp_path_factory):
    """SPINEREG_TEST_WORK (set by CTest: a folder of the build tree), else a pytest temporary folder."""
    d = os.environ.get("SPINEREG_TEST_WORK")
    if d:
        os.makedirs(d, exist_ok=True)
        return d
    return str(tmp_path_factory.mktemp("spinereg"))


@pytest.fixture(scope="session")
def cli():
    """The `spinereg` command line built beside the module (SPINEREG_CLI, set by CTest)."""
    path = os.environ.get("SPINEREG_CLI")
    if not path or not os.access(path, os.X_OK):
        pytest.fail("SPINEREG_CLI must name the spinereg executable (CTest sets it)")
    return path


@pytest.fixture(scope="session")
def case(work):
    """`spinereg phantom --size small --seed 3` (the CLI tests' case), written from Python."""
    return spinereg.phantom(os.path.join(work, "case"), size="small", seed=3)
