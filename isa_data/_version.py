"""The installed version of isa-data (a module of its own so that subpackages need not
import the package top level)."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("isa-data")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.2.0+unknown"
