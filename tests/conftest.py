"""Shared fixtures: the ../shared data folder and a clean HOME for every test run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _shared_dir() -> Path:
    env = os.environ.get("LIVEDANCE_SHARED")
    return Path(env) if env else REPO.parent / "shared"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """../shared/data. Its absence is an error, not a skip: CI always lays it out."""
    data = _shared_dir() / "data"
    assert (data / "motion" / "cmu_subject05").is_dir(), (
        f"shared data not found at {data}; set LIVEDANCE_SHARED to the shared/ folder")
    return data


@pytest.fixture(scope="session")
def cmu_bvh_files(shared_data: Path) -> list[Path]:
    files = sorted((shared_data / "motion" / "cmu_subject05").glob("*.bvh"))
    assert len(files) == 16
    return files


@pytest.fixture(autouse=True, scope="session")
def _isolated_home(tmp_path_factory: pytest.TempPathFactory) -> None:
    # Mesa, onnxruntime and audio servers write caches under $HOME.
    os.environ["HOME"] = str(tmp_path_factory.mktemp("home"))
