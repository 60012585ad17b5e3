"""Field checks for typed configurations: each error names the field, what was expected and what was found."""

from __future__ import annotations

import math


def is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value) -> bool:
    """A finite real number (not a boolean)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def require_int(name: str, value, minimum: int | None = None, maximum: int | None = None) -> None:
    if not is_int(value) or (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        bounds = " and ".join(
            b
            for b in (f">= {minimum}" if minimum is not None else "", f"<= {maximum}" if maximum is not None else "")
            if b
        )
        raise ValueError(f"{name}: expected an integer{' ' + bounds if bounds else ''}, got {value!r}")


def require_number(
    name: str, value, minimum: float | None = None, maximum: float | None = None, positive: bool = False
) -> None:
    """A finite number within [minimum, maximum] (``positive``: > 0)."""
    ok = (
        is_number(value)
        and (not positive or value > 0)
        and (minimum is None or value >= minimum)
        and (maximum is None or value <= maximum)
    )
    if not ok:
        bounds = [
            b
            for b in (
                "> 0" if positive else "",
                f">= {minimum:g}" if minimum is not None else "",
                f"<= {maximum:g}" if maximum is not None else "",
            )
            if b
        ]
        raise ValueError(
            f"{name}: expected a finite number{' ' + ' and '.join(bounds) if bounds else ''}, got {value!r}"
        )
