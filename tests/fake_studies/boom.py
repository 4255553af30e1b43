"""Fake study that prints to stdout, and raises when WORKBENCH_FAKE_BOOM=1."""

from __future__ import annotations

import os

ID = "fake.boom"
TITLE = "Fake study that can fail"
SOURCE = "p. 3"


def run(study) -> None:
    print("noise on stdout from a study")
    if os.environ.get("WORKBENCH_FAKE_BOOM") == "1":
        raise RuntimeError("boom: the fake study failed on purpose")
    study.compare("fake.boom.value", thesis="7.44e14", computed=7.4412e14, quantity="cond(A)")
