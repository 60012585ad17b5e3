"""Recorded driving as evalkit scenes: readers of Argoverse 2 Motion Forecasting (:mod:`~evalkit.scenarios.recorded.av2`)
and sensor logs (:mod:`~evalkit.scenarios.recorded.av2_sensor`) and
CommonRoad (:mod:`~evalkit.scenarios.recorded.commonroad`) files, each returning
:class:`~evalkit.scenarios.recorded.log.RecordedLog` values over one shared conversion: the kinematic rules
(:mod:`~evalkit.scenarios.recorded.kinematics`), the map rules (:mod:`~evalkit.scenarios.recorded.maps`) and the
frames (:mod:`~evalkit.scenarios.recorded.frames`). Imports only :mod:`evalkit.core` and the scenario library;
:mod:`evalkit.scenarios.imported` turns the scenes into a split."""
