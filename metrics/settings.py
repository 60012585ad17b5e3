"""The knobs of the EPDMS sub-metrics that a sensitivity study (``evalkit stability``) turns; NAVSIM's values are
:data:`NOMINAL`, and every score evalkit reports uses them unless a study says otherwise."""

from __future__ import annotations

from dataclasses import dataclass

from evalkit.core import constants as C


@dataclass(frozen=True)
class MetricSettings:
    ttc_horizon_s: float = 1.0
    """TTC projects the ego box at constant velocity every 0.3 s up to (not including) this horizon [s]: NAVSIM's
    0 / 0.3 / 0.6 / 0.9 s; the projections start from every step that leaves the last one inside the 4 s."""
    lk_deviation_m: float = 0.5
    """LK fails after 2 s with the box centre farther than this from the centreline [m]."""
    ep_min_progress_m: float = 5.0
    """EP is 1 when the best progress x multiplier product is at most this [m]."""

    def __post_init__(self):
        for name in ("ttc_horizon_s", "lk_deviation_m", "ep_min_progress_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{name}: expected a positive number, got {value!r}")
        if not 0.3 <= self.ttc_horizon_s <= 3.0:
            raise ValueError(f"ttc_horizon_s: expected 0.3 ... 3 s, got {self.ttc_horizon_s!r}")

    @property
    def ttc_offsets(self) -> tuple[int, ...]:
        """TTC's projection offsets [steps]."""
        return tuple(range(0, int(round(self.ttc_horizon_s / C.SIM_DT_S)), 3))

    def changed(self) -> dict:
        """The knobs set away from NAVSIM's values."""
        return {k: v for k, v in self.__dict__.items() if v != getattr(NOMINAL, k)}


NOMINAL = MetricSettings()
