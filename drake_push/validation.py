"""Checks shared by the configs' validate() methods: each raises one ValueError that names the
value and what was expected."""

import math


def check(condition: bool, message: str) -> None:
    """Raises ValueError(message) unless `condition`."""
    if not condition:
        raise ValueError(message)


def check_finite(name: str, value) -> None:
    """`value` must be a finite real number (not a bool)."""
    check(isinstance(value, (int, float)) and not isinstance(value, bool)
          and math.isfinite(value), f"{name} must be a finite number, got {value!r}")
