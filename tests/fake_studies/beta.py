"""Fake study: qualitative items, vectors, infinities."""

from __future__ import annotations

import numpy as np

ID = "fake.beta"
TITLE = "Fake stability claims"
SOURCE = "Fig. 0.2, p. 2"


def run(study) -> None:
    study.qualitative("fake.beta.fig0_2.shape", passed=True, quantity="monotone response",
                      note="max overshoot 0.0")
    study.qualitative("fake.beta.fig0_2.settle", passed=False, quantity="settles in 10 steps",
                      note="settles in 14 steps")
    study.new("fake.beta.poles", np.array([0.5 + 0.1j, 0.5 - 0.1j, 0.2]), quantity="exact poles")
    study.compare("fake.beta.margin", thesis="inf", computed=float("inf"), quantity="gain margin")
    study.compare("fake.beta.missing", thesis="1.5", computed=None, quantity="delay margin",
                  if_differs="unspecified-in-thesis", note="sampling time not given")
