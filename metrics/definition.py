"""The EPDMS definition every result names: its version, its sub-metrics and their roles (``shared/specs/epdms.md``).

Light on purpose (no numpy): the command line, run configurations and result readers need these names without
importing the scorer.
"""

METRIC_VERSION = "epdms-navsim-v2.2-r2"
"""Bump with every change that can move a score; every result carries it."""
MULTIPLIERS = ("nc", "dac", "ddc", "tlc")
WEIGHTS = {"ep": 5.0, "ttc": 5.0, "lk": 2.0, "hc": 2.0, "ec": 2.0}
METRIC_NAMES = MULTIPLIERS + tuple(WEIGHTS)
FILTERED = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc")
"""The human filter's columns; EC is never filtered (§3.2)."""
