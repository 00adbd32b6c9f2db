"""argparse value types shared by the `drake-push` commands: each rejects bad text with a
message naming the value and what was expected."""

import argparse
import math


def _parse(text: str, convert, valid, expected: str):
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if not valid(value):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def finite_float(text: str) -> float:
    return _parse(text, float, math.isfinite, "a finite number")


def positive_float(text: str) -> float:
    return _parse(text, float, lambda v: math.isfinite(v) and v > 0, "a positive number")


def positive_int(text: str) -> int:
    return _parse(text, int, lambda v: v >= 1, "a positive integer")


def non_negative_int(text: str) -> int:
    return _parse(text, int, lambda v: v >= 0, "an integer >= 0")
