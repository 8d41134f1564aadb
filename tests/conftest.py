"""Shared fixtures: importing usdarm first registers the schema for every test."""

import logging

import pytest

import usdarm  # noqa: F401  (registers the usdArm plugin before any stage exists)


@pytest.fixture(autouse=True)
def _keep_logging():
    """cli.main configures logging on its first call, onto pytest's captured stderr: undo that after each test."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
