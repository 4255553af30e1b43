"""Fake study: comparisons of every status, a table and a figure."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

ID = "fake.alpha"
TITLE = "Fake conditioning table"
SOURCE = "Table 0.1, p. 1"


def run(study) -> None:
    study.compare("fake.alpha.M2.cond", thesis="41.97", computed=41.9712,
                  quantity="cond(A)", params={"P": 20, "M": 2})
    study.compare("fake.alpha.M3.cond", thesis="41.97", computed=41.99,
                  quantity="cond(A)", params={"P": 20, "M": 3})
    study.compare("fake.alpha.M4.cond", thesis="41.97", computed=np.float64(60.0),
                  quantity="cond(A)", params={"P": 20, "M": 4},
                  if_differs="numerical-artifact", note="naive eigenvalues")
    study.compare("fake.alpha.M1.pole", thesis="0.928+0.0973j", computed=0.9281 + 0.09731j,
                  quantity="dominant pole", params={"M": 1})
    study.new("fake.alpha.M1.pole_naive", 0.80 + 0.01j, quantity="naive pole")
    study.table("table0_1", columns=["M", "cond", "pole"],
                rows=[[1, 1.0, 0.928 + 0.0973j], [2, 41.9712, 0.8008 - 0.0j]],
                title="Table 0.1 recomputed")
    fig, ax = plt.subplots(figsize=(3, 2))
    ax.plot([0, 1, 2], [0, 1, 0.5])
    study.figure("fig0_1", fig)
    study.log("Alpha ran to completion.")
