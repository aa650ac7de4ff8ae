"""Validation of settings: each field against its spec, and the cross-field rules.

:func:`from_mapping` builds a settings object from a flat ``{name: value}`` mapping and
:func:`validate` checks it, raising :class:`~kideepc_ros.core.config.ConfigError` naming the
parameter.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .config import ConfigError, ControllerSettings, SimSettings, field_specs
from .dimensions import hankel_shape, min_data_length, reduced_rank
from .excitation import centre_range
from .model import N_DYN, N_INPUT


def _check_field(f: dataclasses.Field, value: Any) -> Any:
    meta = f.metadata
    name = f.name
    expected = f.type

    def fail(why: str) -> ConfigError:
        return ConfigError(f"parameter '{name}' {why} (got {value!r}; unit {meta['unit']}: "
                           f"{meta['description']})")

    def check_number(x: Any, kind: type) -> float | int:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise fail(f"must be a {kind.__name__}")
        if kind is int and not float(x).is_integer():
            raise fail("must be an integer")
        if not math.isfinite(x):
            raise fail("must be finite")
        low, high = meta["low"], meta["high"]
        if low is not None and (x <= low if meta["low_open"] else x < low):
            raise fail(f"must be {'>' if meta['low_open'] else '>='} {low}"
                       + (f" and <= {high}" if high is not None else ""))
        if high is not None and x > high:
            raise fail(f"must be <= {high}" + (f" and >= {low}" if low is not None else ""))
        return kind(x)

    def check_list(items: str) -> list:
        length = meta["length"]
        if not isinstance(value, (list, tuple)) or (length is not None and len(value) != length):
            raise fail(f"must be a list of {items}" if length is None
                       else f"must be a list of {length} {items}")
        return list(value)

    if expected == "str":
        if meta["choices"]:
            if not isinstance(value, str) or value not in meta["choices"]:
                raise fail(f"must be one of {', '.join(meta['choices'])}")
        elif not isinstance(value, str):
            raise fail("must be a string")
        if meta["required"] and not value:
            raise fail("is required")
        return value
    if expected == "bool":
        if not isinstance(value, bool):
            raise fail("must be true or false")
        return value
    if expected == "int":
        return check_number(value, int)
    if expected == "float":
        return check_number(value, float)
    if expected == "list[float]":
        return [check_number(v, float) for v in check_list("numbers")]
    if expected == "list[str]":
        items = check_list("strings")
        if not all(isinstance(v, str) for v in items):
            raise fail("must be a list of strings")
        return items
    raise AssertionError(f"unsupported field type {expected}")  # pragma: no cover


def _check_pair(settings: Any, low: str, high: str) -> None:
    lows, highs = getattr(settings, low), getattr(settings, high)
    for i, (a, b) in enumerate(zip(lows, highs, strict=True)):
        if a > b:
            raise ConfigError(f"parameter '{low}'[{i}] = {a} must be <= '{high}'[{i}] = {b}")


def validate(settings: Any) -> Any:
    """Check every field of ``settings`` in place; return it. Raises :class:`ConfigError`."""
    for f in field_specs(type(settings)):
        setattr(settings, f.name, _check_field(f, getattr(settings, f.name)))
    if isinstance(settings, (ControllerSettings, SimSettings)):
        _check_pair(settings, "u_min", "u_max")
    if isinstance(settings, ControllerSettings):
        _check_pair(settings, "x_dyn_min", "x_dyn_max")
        for name, bound, index in (("path_speed", "x_dyn_max", 0),
                                   ("path_turn_rate", "x_dyn_max", 1)):
            if getattr(settings, name) > getattr(settings, bound)[index]:
                raise ConfigError(f"parameter '{name}' = {getattr(settings, name)} must be <= "
                                  f"'{bound}'[{index}] = {getattr(settings, bound)[index]}")
        if settings.lambda_sigma_max < settings.lambda_sigma:
            raise ConfigError(f"parameter 'lambda_sigma_max' = {settings.lambda_sigma_max} "
                              f"must be >= 'lambda_sigma' = {settings.lambda_sigma}")
        if settings.excitation_handover_samples > settings.data_length // 2:
            raise ConfigError(
                f"parameter 'excitation_handover_samples' = "
                f"{settings.excitation_handover_samples} must be <= data_length / 2 = "
                f"{settings.data_length // 2} (the rest of the collection is the multi-sine)")
        needed = min_data_length(settings)
        if settings.data_length < needed:
            raise ConfigError(
                f"parameter 'data_length' must be >= {needed} for method '{settings.method}' "
                f"with t_ini={settings.t_ini}, horizon={settings.horizon} (persistency of "
                f"excitation of order L + n needs T >= 3 (L + n) - 1); got "
                f"{settings.data_length}")
        if settings.method != "nmpc" and settings.hankel_form == "reduced":
            rows, columns = hankel_shape(settings)
            rank = reduced_rank(settings)
            if not settings.hankel_rank and settings.method == "kideepc":
                rank = N_INPUT * settings.window + N_DYN + 1  # fewest the data-chosen order keeps
            if rank > min(rows, columns):
                raise ConfigError(
                    f"parameter 'hankel_rank' = {rank} must be <= {min(rows, columns)} "
                    f"(rows {rows}, columns {columns} of [H_u; H_x; 1'] for method "
                    f"'{settings.method}')")
        if settings.excitation_center == "reference_speed":
            amplitude = settings.excitation_amplitude[0]
            low, high = centre_range(amplitude, settings.u_min[0], settings.u_max[0])
            if low > high:
                floor, ceiling = low - amplitude, high + amplitude  # the u_v range allowed
                raise ConfigError(
                    f"parameter 'excitation_amplitude'[0] = {amplitude} must be <= "
                    f"{(ceiling - floor) / 2.0} with excitation_center 'reference_speed' "
                    f"(u_v within [{floor}, u_max = {ceiling}])")
        for i in range(N_INPUT):
            if i == 0 and settings.excitation_center == "reference_speed":
                continue
            lo = settings.excitation_offset[i] - settings.excitation_amplitude[i]
            hi = settings.excitation_offset[i] + settings.excitation_amplitude[i]
            if lo < settings.u_min[i] or hi > settings.u_max[i]:
                raise ConfigError(
                    f"parameter 'excitation_amplitude'[{i}] with 'excitation_offset'[{i}] "
                    f"spans [{lo}, {hi}], outside [u_min, u_max] = "
                    f"[{settings.u_min[i]}, {settings.u_max[i]}]")
    return settings


def from_mapping(settings_type: type, values: dict[str, Any], *, source: str = "") -> Any:
    """Build and validate settings from a flat ``{name: value}`` mapping.

    Unknown names are refused so a typo cannot silently fall back to a default.
    """
    known = {f.name for f in field_specs(settings_type)}
    unknown = sorted(set(values) - known)
    if unknown:
        where = f" in {source}" if source else ""
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}{where}; known: "
                          f"{', '.join(sorted(known))}")
    return validate(settings_type(**values))
