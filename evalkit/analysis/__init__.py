"""Analysis: what is read off finished runs.

Owns the statistics (:mod:`~evalkit.analysis.stats`), paired comparison and the regression gate
(:mod:`~evalkit.analysis.compare`), sweeps (:mod:`~evalkit.analysis.sweep`), agreement of the protocols
(:mod:`~evalkit.analysis.agreement`), stability under perturbation (:mod:`~evalkit.analysis.stability`), statistical
power (:mod:`~evalkit.analysis.power`) and the HTML report (:mod:`~evalkit.analysis.report`). May import every layer
below it (it runs sweeps through :mod:`evalkit.run`); only the commands import it.
"""
