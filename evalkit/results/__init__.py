"""Results: what a run writes and reads back.

Owns the per-scene record (:mod:`~evalkit.results.records`), the run directory and its files
(:mod:`~evalkit.results.rundir`: ``run.json``, ``summary.json``, the group files, resume), the typed run files
(:mod:`~evalkit.results.runfiles`: ``RunMeta``, ``RunSummary``, the comparability rule), the score tables and
leaderboards (:mod:`~evalkit.results.tables`), a finished run packed as a reproducible archive
(:mod:`~evalkit.results.archive`) and the provenance every result carries (:mod:`~evalkit.results.provenance`).
May import :mod:`evalkit.core`, :mod:`evalkit.metrics`, :mod:`evalkit.scenarios`, :mod:`evalkit.agents` and
:mod:`evalkit.config`; nothing that simulates, runs or analyses.
"""
