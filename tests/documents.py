"""PLANT.toml documents shared by the review, schema and CLI tests."""

from __future__ import annotations

BASE = """\
[plant]
kind = "tf"
num = [1.0]
den = [1.0, 1.0]
Ts = 0.3

[model]
n = 8

[controller]
P = 8
M = 1
"""
"""A first-order lag, n = P = 8, M = 1: the smallest valid document."""


def table41(M: int) -> str:
    """The Table 4.1 process (n = P = 20) with control horizon ``M``."""
    return f"""\
[plant]
kind = "dtf"
num = [0, 0.0014, 0.0054]
den = [1, -1.94, 0.9527]

[model]
n = 20

[controller]
P = 20
M = {M}
"""
