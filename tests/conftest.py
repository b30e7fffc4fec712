"""Shared fixtures: repository paths and the optional Unitree reference models beside the checkout."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
REFERENCE_DIR = REPO_ROOT.parent / "shared" / "reference" / "unitree"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """Unitree's reference MJCF; tests that compare against it skip (with the reason) when it is absent."""
    if not (REFERENCE_DIR / "g1" / "g1_23dof.xml").is_file():
        pytest.skip(f"Unitree reference models not found at {REFERENCE_DIR} (needs ../shared beside the checkout)")
    return REFERENCE_DIR


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """A tiny untrained G1 vision and blind checkpoint pair (tests/tiny_checkpoint.py), one per test module."""
    from tiny_checkpoint import tiny_checkpoint

    out = tmp_path_factory.mktemp("ckpt")
    return {kind: tiny_checkpoint("g1", kind, out / f"{kind}.pt", seed) for seed, kind in enumerate(("vision", "blind"))}
