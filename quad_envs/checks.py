"""Argument checks the envs share: each error names the setting and what it must be."""

from typing import Any

import numpy as np


def check_choice(name: str, value: Any, allowed: tuple) -> None:
    """:raises ValueError: naming ``name`` and the allowed values when ``value`` is not one of them"""
    if value not in allowed:
        raise ValueError(f"Unknown {name} {value!r}: expected one of {allowed}")


def check_rates(physics_hz: Any, control_hz: Any) -> None:
    """:raises ValueError: unless both rates are positive integers and ``physics_hz`` a multiple of ``control_hz``"""
    for name, rate in (("physics_hz", physics_hz), ("control_hz", control_hz)):
        if isinstance(rate, (bool, np.bool_)) or not isinstance(rate, (int, np.integer)) or rate < 1:
            raise ValueError(f"{name} must be a positive integer, got {rate!r}")
    if physics_hz % control_hz != 0:
        raise ValueError(f"physics_hz={physics_hz} must be a multiple of control_hz={control_hz} (e.g. 240 and 30, 48 or 240)")
