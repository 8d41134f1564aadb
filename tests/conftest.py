"""Shared fixtures: importing usdarm first registers the schema for every test."""

import usdarm  # noqa: F401  (registers the usdArm plugin before any stage exists)
