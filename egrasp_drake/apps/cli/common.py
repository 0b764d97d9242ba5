"""What every ``egrasp`` command shares: the parser class that reports usage
errors instead of exiting, the argument types (each refuses a bad value with
a message naming it), the typed options made once from argparse's namespace
(:func:`options_from`), and JSON output from result dataclasses
(:func:`print_json`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from egrasp_drake.estimation.errors import EgraspError
from egrasp_drake.estimation.validation import MAX_COORDINATE

__all__ = [
    "InputError",
    "Parser",
    "UsageError",
    "cone_angle",
    "fraction",
    "gripper_arg",
    "nonnegative_float",
    "options_from",
    "parse_base_pose",
    "pixel_list",
    "positive_int",
    "print_json",
    "to_jsonable",
    "transform_file",
]


class UsageError(Exception):
    """A command-line usage problem (argparse's ``error``), reported by ``main``."""

    def __init__(self, parser: argparse.ArgumentParser, message: str):
        super().__init__(message)
        self.parser = parser


class InputError(EgraspError):
    """A command-line input (a file's content, or options that contradict each other)
    cannot be used; the message names it and says what to do."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of exiting, so ``main`` returns its status."""

    def error(self, message):  # noqa: D401 (argparse API)
        raise UsageError(self, message)


#: namespace entries that are the parser's own, not a command's options
_PARSER_KEYS = ("command", "command_module")


def options_from(cls, namespace: argparse.Namespace):
    """The typed options ``cls`` (a dataclass whose fields are the command's
    argparse destinations) from ``namespace``; made once, where the command
    line is parsed.  A destination without a field (or a field without a
    destination) is a programming error and raises ``TypeError`` here."""
    values = {k: v for k, v in vars(namespace).items() if k not in _PARSER_KEYS}
    return cls(**values)


# -- JSON output ----------------------------------------------------------------------------
def to_jsonable(value):
    """``value`` as plain JSON values: an object with ``to_dict()`` by it, another
    dataclass by its fields, numpy arrays and scalars as lists and numbers,
    paths as text; mappings and sequences item by item."""
    if hasattr(value, "to_dict"):
        return to_jsonable(value.to_dict())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def print_json(result) -> None:
    """Print a command's result as indented JSON (the one place JSON is printed)."""
    print(json.dumps(to_jsonable(result), indent=2))


# -- argument types -------------------------------------------------------------------------
def _number(text: str, convert, not_a_number: str, ok, out_of_range: str):
    """``convert(text)`` if it converts and passes ``ok``; else argparse's error
    with the message for the case (each names the value given)."""
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(not_a_number) from None
    if not ok(value):
        raise argparse.ArgumentTypeError(out_of_range)
    return value


def positive_int(text: str) -> int:
    return _number(
        text, int, f"{text!r} is not an integer", lambda n: n >= 1, f"{text!r} must be >= 1"
    )


def nonnegative_float(text: str) -> float:
    return _number(
        text,
        float,
        f"expected a number, got {text!r}",
        lambda v: bool(np.isfinite(v) and v >= 0),
        f"must be a finite number >= 0, got {text!r}",
    )


def fraction(text: str) -> float:
    return _number(
        text,
        float,
        f"expected a fraction, got {text!r}",
        lambda v: 0.0 <= v < 1.0,
        f"must be in [0, 1), got {text!r}",
    )


def cone_angle(text: str) -> float:
    """An approach cone's half-angle in degrees, in (0, 180]."""
    return _number(
        text,
        float,
        f"from-above angle {text!r} is not a number of degrees",
        lambda deg: 0.0 < deg <= 180.0,
        f"from-above angle {text!r} must be in (0, 180] degrees",
    )


def gripper_arg(text: str):
    from egrasp_drake.estimation.gripper import gripper_by_name

    try:
        return gripper_by_name(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_base_pose(text: str) -> np.ndarray:
    """``"X,Y,Z"`` or ``"X,Y,Z,YAW"`` (metres, YAW in degrees about z) -> X_WB (4x4)."""
    parts = [s.strip() for s in text.split(",")]
    try:
        values = [float(s) for s in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"base pose {text!r} is not X,Y,Z or X,Y,Z,YAW (numbers; metres and degrees)"
        ) from None
    if len(values) not in (3, 4) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(
            f"base pose {text!r} must be 3 or 4 finite numbers X,Y,Z[,YAW] (metres, degrees)"
        )
    yaw_deg = values[3] if len(values) == 4 else 0.0
    if max(abs(v) for v in values[:3]) > MAX_COORDINATE or abs(yaw_deg) > 360.0:
        raise argparse.ArgumentTypeError(
            f"base pose {text!r}: X, Y, Z must be within {MAX_COORDINATE:g} m of the origin of W "
            "and YAW "
            "within 360 degrees (metres, not millimetres?)"
        )
    yaw = math.radians(yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = values[:3]
    return T


def pixel_list(n: int, what: str):
    """An argument type: ``n`` comma-separated pixel numbers (rounded), named ``what``."""

    def parse(text: str):
        try:
            vals = [float(x) for x in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} {text!r} is not {n} comma-separated pixel numbers"
            ) from None
        if not all(math.isfinite(v) for v in vals):
            raise argparse.ArgumentTypeError(f"{what} {text!r}: pixel numbers must be finite")
        vals = [int(round(v)) for v in vals]
        if len(vals) != n:
            raise argparse.ArgumentTypeError(
                f"{what} {text!r} must be {n} comma-separated pixel numbers"
            )
        return tuple(vals)

    return parse


def transform_file(text: str) -> np.ndarray:
    """A 4x4 transform from a .npy file or 16 comma-separated numbers (row-major)."""
    p = Path(text)
    try:
        T = (
            np.load(p, allow_pickle=False)
            if p.suffix == ".npy"
            else np.array([float(x) for x in text.split(",")])
        )
    except (OSError, ValueError) as exc:
        raise argparse.ArgumentTypeError(
            f"transform {text!r}: {exc} (expected a .npy 4x4 or 16 numbers)"
        ) from None
    T = np.asarray(T, dtype=float).reshape(-1)
    if T.size != 16:
        raise argparse.ArgumentTypeError(
            f"transform {text!r} has {T.size} numbers; expected 16 (a 4x4)"
        )
    return T.reshape(4, 4)
