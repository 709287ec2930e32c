"""The result codes of the forward statics: the package's one enumeration."""

from __future__ import annotations

from .._core.results import RESULTS

StaticsStatus = RESULTS  # the statics' name of the package's result codes
