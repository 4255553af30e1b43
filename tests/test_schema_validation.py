"""PLANT.toml input validation (workbench.app.spec): every malformed document is
a one-line WorkbenchError naming the file and the ``[table].field`` (exit code 2 of
``workbench review``, no traceback), and a grammar-driven fuzz test that parse()
never raises anything else.  Also the ``[fractional]`` table (ch. 8)."""

from __future__ import annotations

import copy
import datetime
import json
import math
import re
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from tests.documents import BASE, table41
from workbench.app.cli import main
from workbench.app.spec import (
    MAX_CHANNELS,
    MAX_MAGNITUDE,
    MAX_SIZE,
    Spec,
    _first_response,
    _parse_plant,
    _Reader,
    _Table,
    load_toml,
    parse,
)
from workbench.base.errors import WorkbenchError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))

DTF = table41(2)

STEP = """\
[plant]
kind = "step"
S = [0.2, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0, 1.0]
Ts = 0.5

[model]
n = 4
slow = "dmc"

[controller]
P = 6
M = 1
"""

MIMO = """\
[plant]
kind = "mimo"
Ts = 2.5
channel_kind = "tf"
num = [[[12.8], [-18.9]], [[6.6], [-19.4]]]
den = [[[16.7, 1], [21.0, 1]], [[10.9, 1], [14.4, 1]]]
delay = [[1, 3], [7, 3]]

[model]
n = 30

[controller]
P = 20
M = 2
lam = 0.1

[simulation]
steps = 80
setpoint = [1.0, 0.0]
"""

MIMO_DTF = """\
[plant]
kind = "mimo"
channel_kind = "dtf"
num = [[[0, 0.5], [0, 0.2]], [[0, 0.1], [0, 0.4]]]
den = [[[1, -0.5], [1, -0.8]], [[1, -0.6], [1, -0.4]]]

[model]
n = [6, 7]

[controller]
P = [8, 8]
M = [2, 2]
"""


def edit(text: str, old: str, new: str) -> str:
    """``text`` with ``old`` replaced; ``old`` must occur (a stale case fails loudly)."""
    assert old in text, f"{old!r} not in the base document"
    return text.replace(old, new, 1)


def add(text: str, table: str) -> str:
    return text + "\n" + table + "\n"


# --------------------------------------------------------------------------- the table of cases
# (id, document, field the message must name right after the file name, fragment of
# what was expected)
CASES = [
    # --- tables and keys
    ("missing_table", BASE.replace("[model]\nn = 8\n", ""), "[model]", "missing required table"),
    ("missing_plant", "[model]" + BASE.split("[model]")[1], "[plant]", "missing required table"),
    ("missing_key", edit(BASE, "P = 8\n", ""), "[controller].P", "missing required key"),
    ("unknown_table", add(BASE, "[simulaton]\nsteps = 3"), "[simulaton]", "unknown table"),
    ("unknown_top_key", "gain = 2\n" + BASE, "gain", "unknown top-level key"),
    ("unknown_key", edit(BASE, "M = 1", "M = 1\nlambda = 0.1"), "[controller].lambda",
     "unknown key"),
    ("unknown_subtable", add(BASE, "[plant.extra]\nx = 1"), "[plant].extra", "unknown key"),
    ("unknown_nested_A2", edit(BASE, "n = 8", "n = 8\nslow = {A2 = [1, -0.7], B = 1}"),
     "[model].slow.B", "unknown key"),
    ("unknown_nested_fit", edit(BASE, "n = 8", "n = 8\nslow = {fit = 1, order = 2}"),
     "[model].slow.order", "unknown key"),
    ("unknown_observer_key", add(BASE, '[observer]\nkind = "kalman"\nW = 1\nQ = 2'),
     "[observer].Q", "unknown key"),
    ("unknown_constraint", add(BASE, "[constraints]\nx = [-1, 1]"), "[constraints].x",
     "unknown key"),
    ("unknown_simulation_key", add(BASE, "[simulation]\nstep = 10"), "[simulation].step",
     "unknown key"),
    ("unknown_mismatch_key", add(BASE, "[mismatch]\ngain_error = 0.1"),
     "[mismatch].gain_error", "unknown key"),
    ("unknown_ff_key", add(BASE, "[feedforward]\nnum = [1]\nden = [2, 1]\nTs = 1"),
     "[feedforward].Ts", "unknown key"),
    ("unknown_qp_key", add(BASE, '[qp]\nsolver = "daqp"'), "[qp].solver", "unknown key"),
    ("quoted_key_newline", edit(BASE, "M = 1", 'M = 1\n"a\\nb" = 1'), '[controller]."a\\nb"',
     "unknown key"),
    ("table_is_number", "plant = 3\n" + BASE.split("\n", 6)[-1], "[plant]", "expected a table"),
    ("array_of_tables", BASE.replace("[controller]", "[[controller]]"), "[controller]",
     "expected a table"),
    # --- wrong types; booleans are not numbers; floats are not integers
    ("kind_number", edit(BASE, 'kind = "tf"', "kind = 3"), "[plant].kind", "expected one of"),
    ("den_string", edit(BASE, "den = [1.0, 1.0]", 'den = "1 1"'), "[plant].den",
     "list of numbers"),
    ("num_nested", edit(BASE, "num = [1.0]", "num = [[1.0]]"), "[plant].num",
     "list of numbers"),
    ("P_string", edit(BASE, "P = 8", 'P = "8"'), "[controller].P", "integer"),
    ("P_float", edit(BASE, "P = 8", "P = 8.0"), "[controller].P", "integer"),
    ("n_float", edit(BASE, "n = 8", "n = 8.5"), "[model].n", "integer"),
    ("P_list_siso", edit(BASE, "P = 8", "P = [8]"), "[controller].P", "integer"),
    ("Ts_bool", edit(BASE, "Ts = 0.3", "Ts = true"), "[plant].Ts", "got true"),
    ("Ts_datetime", edit(BASE, "Ts = 0.3", "Ts = 1997-05-01T07:32:00Z"), "[plant].Ts",
     "got 1997-05-01 07:32:00+00:00"),
    ("setpoint_date", add(BASE, "[simulation]\nsetpoint = 1997-05-01"),
     "[simulation].setpoint", "number"),
    ("num_bool", edit(BASE, "num = [1.0]", "num = [true]"), "[plant].num", "list of numbers"),
    ("P_bool", edit(BASE, "P = 8", "P = true"), "[controller].P", "got true"),
    ("lam_bool", edit(BASE, "M = 1", "M = 1\nlam = false"), "[controller].lam", "weight"),
    ("setpoint_bool", add(BASE, "[simulation]\nsetpoint = true"), "[simulation].setpoint",
     "number"),
    ("steps_bool", add(BASE, "[simulation]\nsteps = true"), "[simulation].steps", "integer"),
    ("bound_bool", add(BASE, "[constraints]\ny = [false, true]"), "[constraints].y",
     "[lo, hi]"),
    ("mismatch_gain_bool", add(BASE, "[mismatch]\ngain = true"), "[mismatch].gain", "finite"),
    ("steady_state_int", edit(BASE, "n = 8", "n = 8\nsteady_state = 1"),
     "[model].steady_state", "true or false"),
    ("hold_string", edit(STEP, "Ts = 0.5", 'Ts = 0.5\nhold = "yes"'), "[plant].hold",
     "true or false"),
    ("slow_bool", edit(BASE, "n = 8", "n = 8\nslow = true"), "[model].slow", '"exact"'),
    ("fit_float", edit(BASE, "n = 8", "n = 8\nslow = 1.0"), "[model].slow", '"exact"'),
    ("observer_kind_list", add(BASE, '[observer]\nkind = ["dmc"]'), "[observer].kind",
     "expected one of"),
    ("rcond_string", edit(BASE, "M = 1", 'M = 1\nsolve = "pinv"\nrcond = "1e-6"'),
     "[controller].rcond", "positive"),
    ("N_FB_float", add(BASE, '[observer]\nkind = "nfb"\nN_FB = 2.0'), "[observer].N_FB",
     "integer"),
    # --- horizons: M <= P (per channel for MIMO)
    ("M_gt_P", edit(BASE, "M = 1", "M = 9"), "[controller].M", "M <= P"),
    ("M_gt_P_mimo_channel", edit(MIMO, "M = 2", "M = [2, 21]"), "[controller].M[1]",
     "M <= P"),
    ("M_gt_P_mimo_lists", edit(MIMO_DTF, "M = [2, 2]", "M = [9, 2]"), "[controller].M[0]",
     "M <= P"),
    ("P_wrong_length_mimo", edit(MIMO, "P = 20", "P = [20, 20, 20]"), "[controller].P",
     "one value per output (2)"),
    ("M_wrong_length_mimo", edit(MIMO, "M = 2", "M = [2]"), "[controller].M",
     "one value per input (2)"),
    ("n_zero", edit(BASE, "n = 8", "n = 0"), "[model].n", ">= 1"),
    ("P_zero", edit(BASE, "P = 8", "P = 0"), "[controller].P", ">= 1"),
    ("M_negative", edit(BASE, "M = 1", "M = -1"), "[controller].M", ">= 1"),
    # --- Ts and dead times
    ("Ts_zero", edit(BASE, "Ts = 0.3", "Ts = 0"), "[plant].Ts", "positive"),
    ("Ts_negative", edit(BASE, "Ts = 0.3", "Ts = -0.3"), "[plant].Ts", "positive"),
    ("Ts_nan", edit(BASE, "Ts = 0.3", "Ts = nan"), "[plant].Ts", "got nan"),
    ("Ts_inf", edit(BASE, "Ts = 0.3", "Ts = inf"), "[plant].Ts", "got inf"),
    ("Ts_missing_tf", edit(BASE, "Ts = 0.3\n", ""), "[plant].Ts", "missing required key"),
    ("Ts_step_zero", edit(STEP, "Ts = 0.5", "Ts = 0.0"), "[plant].Ts", "positive"),
    ("step_mimo_rows", edit(STEP, "S = [0.2, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0, 1.0]",
                            "S = [[0.2, 0.1], [0.5, 0.3], [0.7, 0.4]]"),
     "[plant].S", "only SISO step data are read"),
    ("step_mimo_nested", edit(STEP, "S = [0.2, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0, 1.0]",
                              "S = [0.2, [0.5, 0.3]]"), "[plant].S", "kind = \"mimo\""),
    ("Ts_mimo_negative", edit(MIMO, "Ts = 2.5", "Ts = -2.5"), "[plant].Ts", "positive"),
    ("delay_negative_tf", edit(BASE, "Ts = 0.3", "Ts = 0.3\ndelay = -0.5"), "[plant].delay",
     ">= 0"),
    ("delay_negative_dtf", edit(DTF, "den = [1, -1.94, 0.9527]",
                                "den = [1, -1.94, 0.9527]\ndelay = -1"), "[plant].delay",
     ">= 0"),
    ("delay_fraction_dtf", edit(DTF, "den = [1, -1.94, 0.9527]",
                                "den = [1, -1.94, 0.9527]\ndelay = 1.5"), "[plant].delay",
     "whole number"),
    ("delay_negative_mimo", edit(MIMO, "delay = [[1, 3], [7, 3]]", "delay = [[1, -3], [7, 3]]"),
     "[plant].delay[0][1]", ">= 0"),
    ("delay_shape_mimo", edit(MIMO, "delay = [[1, 3], [7, 3]]", "delay = [[1, 3]]"),
     "[plant].delay", "2 x 2"),
    ("model_delay_negative", edit(BASE, "n = 8", "n = 8\ndelay = -1"), "[model].delay",
     ">= 0"),
    ("mismatch_delay_negative", add(BASE, "[mismatch]\ndelay = -2"), "[mismatch].delay",
     ">= 0"),
    ("ff_delay_negative", add(BASE, "[feedforward]\nnum = [1]\nden = [2, 1]\ndelay = -1"),
     "[feedforward].delay", ">= 0"),
    # --- nan / inf wherever a finite number is expected
    ("num_nan", edit(BASE, "num = [1.0]", "num = [nan]"), "[plant].num", "got [nan]"),
    ("den_inf", edit(BASE, "den = [1.0, 1.0]", "den = [1.0, inf]"), "[plant].den",
     "list of numbers"),
    ("delay_inf", edit(BASE, "Ts = 0.3", "Ts = 0.3\ndelay = inf"), "[plant].delay", "got inf"),
    ("S_nan", edit(STEP, "1.0, 1.0]", "1.0, nan]"), "[plant].S", "list of numbers"),
    ("mimo_num_inf", edit(MIMO, "[[[12.8]", "[[[inf]"), "[plant].num[0][0]",
     "list of numbers"),
    ("lam_nan", edit(BASE, "M = 1", "M = 1\nlam = nan"), "[controller].lam", "got nan"),
    ("lam_list_inf", edit(BASE, "M = 1", "M = 1\nlam = [inf]"), "[controller].lam[0]",
     "weight"),
    ("gamma_y_inf", edit(BASE, "M = 1", "M = 1\ngamma_y = inf"), "[controller].gamma_y",
     "weight"),
    ("gamma_s_nan", edit(BASE, "n = 8", "n = 8\nsteady_state = true").replace(
        "M = 1", "M = 1\ngamma_s = nan"), "[controller].gamma_s", "weight"),
    ("rcond_inf", edit(BASE, "M = 1", 'M = 1\nsolve = "pinv"\nrcond = inf'),
     "[controller].rcond", "got inf"),
    ("slow_pole_nan", edit(BASE, "n = 8", "n = 8\nslow = [nan]"), "[model].slow[0]",
     "real pole"),
    ("slow_pair_inf", edit(BASE, "n = 8", "n = 8\nslow = [[0.5, inf], [0.5, -inf]]"),
     "[model].slow[0]", "real pole"),
    ("A2_nan", edit(BASE, "n = 8", "n = 8\nslow = {A2 = [1, nan]}"), "[model].slow.A2",
     "list of numbers"),
    ("beta_nan", add(BASE, '[observer]\nkind = "beta"\nbeta = nan'), "[observer].beta",
     "[0, 1]"),
    ("kalman_W_inf", add(BASE, '[observer]\nkind = "kalman"\nW = inf'), "[observer].W",
     "variance"),
    ("lee_morari_f_nan", add(BASE, '[observer]\nkind = "lee_morari"\nf = nan'),
     "[observer].f", "[0, 1]"),
    ("D2_inf", add(BASE, '[observer]\nkind = "integrator"\nD2 = [1, -inf]'), "[observer].D2",
     "list of numbers"),
    ("bound_nan", add(BASE, "[constraints]\ny = [nan, 1.0]"), "[constraints].y", "nan"),
    ("per_step_bound_nan", add(BASE, "[constraints]\nu = [[-1, nan]]"),
     "[constraints].u[0]", "nan"),
    ("mismatch_gain_inf", add(BASE, "[mismatch]\ngain = -inf"), "[mismatch].gain", "finite"),
    ("setpoint_nan", add(BASE, "[simulation]\nsetpoint = nan"), "[simulation].setpoint",
     "got nan"),
    ("setpoint_list_nan", add(BASE, "[simulation]\nsetpoint = [1.0, nan]"),
     "[simulation].setpoint[1]", "got nan"),
    ("disturbance_inf", add(BASE, "[simulation]\ndisturbance = inf"),
     "[simulation].disturbance", "got inf"),
    ("mimo_setpoint_inf", edit(MIMO, "setpoint = [1.0, 0.0]", "setpoint = [1.0, -inf]"),
     "[simulation].setpoint[1]", "got -inf"),
    ("ff_gamma_nan", add(BASE, "[feedforward]\nnum = [1]\nden = [2, 1]\ngamma = nan"),
     "[feedforward].gamma", "weight"),
    ("lp_psi_inf", add(BASE, "[lp]\npsi = inf"), "[lp].psi", "weight"),
    ("fractional_lam0_nan", add(BASE, "[fractional]\nlam0 = nan"), "[fractional].lam0",
     "weight"),
    # --- unit-interval and sign checks
    ("beta_above_one", add(BASE, '[observer]\nkind = "beta"\nbeta = 1.5'), "[observer].beta",
     "[0, 1]"),
    ("ignored_beta_above_one", add(BASE, '[observer]\nkind = "dmc"\nbeta = 2'),
     "[observer].beta", "[0, 1]"),
    ("lee_morari_fb_above_one", add(BASE, '[observer]\nkind = "lee_morari"\nf = 0.5\nfb = 3'),
     "[observer].fb", "[0, 1]"),
    ("kalman_V_zero", add(BASE, '[observer]\nkind = "kalman"\nV = 0'), "[observer].V",
     "> 0"),
    ("lam_negative", edit(BASE, "M = 1", "M = 1\nlam = -0.1"), "[controller].lam", ">= 0"),
    # --- [constraints]: lo <= hi, satisfiable, the steady state admissible
    ("du_lo_gt_hi", add(BASE, "[constraints]\ndu = [1, -1]"), "[constraints].du",
     "lo <= hi"),
    ("u_step_lo_gt_hi", edit(BASE, "M = 1", "M = 2") + "\n[constraints]\nu = [[0, 1], [2, 1]]\n",
     "[constraints].u[1]", "lo <= hi"),
    ("mimo_channel_lo_gt_hi", add(MIMO_DTF, "[constraints]\nu = [[[-1, 1], [1, -1]], "
                                            "[[-1, 1], [-1, 1]]]"),
     "[constraints].u[0][1]", "lo <= hi"),
    ("u_never_met", add(BASE, "[constraints]\nu = [inf, inf]"), "[constraints].u",
     "no value meets"),
    ("y_never_met", add(BASE, "[constraints]\ny = [-inf, -inf]"), "[constraints].y",
     "no value meets"),
    ("bounds_empty", add(BASE, "[constraints]\ny = []"), "[constraints].y", "[lo, hi]"),
    ("bounds_scalar", add(BASE, "[constraints]\ny = 1.5"), "[constraints].y", "[lo, hi]"),
    ("bounds_three", add(BASE, "[constraints]\ny = [-1, 0, 1]"), "[constraints].y[0]",
     "[lo, hi]"),
    ("bounds_per_step_length", add(BASE, "[constraints]\ny = [[0, 1], [0, 2]]"),
     "[constraints].y", "8 per-step"),
    ("bounds_per_channel_width", add(MIMO_DTF, "[constraints]\nu = [[[-1, 1]], [[-1, 1]]]"),
     "[constraints].u[0]", "2 [lo, hi] pairs"),
    ("du_excludes_zero", add(BASE, "[constraints]\ndu = [0.1, 0.5]"), "[constraints].du",
     "du = 0"),
    ("mimo_du_excludes_zero", add(MIMO_DTF, "[constraints]\ndu = [[[-1, 1], [-1, -0.5]], "
                                            "[[-1, 1], [-1, 1]]]"),
     "[constraints].du", "input 1"),
    ("first_step_du_excludes_zero", edit(BASE, "M = 1", "M = 2")
     + "\n[constraints]\ndu = [[0.1, 1], [-1, 1]]\n", "[constraints].du", "du = 0"),
    ("setpoint_outside_first_y", add(BASE, "[constraints]\ny = " + json.dumps(
        [[-0.5, 0.5]] + [[-2, 2]] * 7) + "\n[simulation]\nsetpoint = 1.0"),
     "[simulation].setpoint", "outside [constraints].y = [-0.5, 0.5]"),
    ("setpoint_outside_y", add(BASE, "[constraints]\ny = [-1.5, 1.5]\n[simulation]\n"
                                     "setpoint = 2.0"), "[simulation].setpoint",
     "outside [constraints].y"),
    ("default_setpoint_outside_y", add(BASE, "[constraints]\ny = [-0.5, 0.5]\n[simulation]\n"
                                             "steps = 10"), "[simulation].setpoint",
     "outside [constraints].y"),
    ("final_setpoint_outside_y", add(BASE, "[constraints]\ny = [-1.5, 1.5]\n[simulation]\n"
                                           "setpoint = [0.5, 1.0, 2.0]"),
     "[simulation].setpoint", "2"),
    ("setpoint_needs_big_u", add(BASE, "[constraints]\nu = [-0.5, 0.5]\n[simulation]\n"
                                       "setpoint = 1.0"), "[simulation].setpoint",
     "u = G(1)^-1 (r - w) = 1"),
    ("disturbance_needs_big_u", add(BASE, "[constraints]\nu = [-0.5, 0.5]\n[simulation]\n"
                                          "setpoint = 0.0\ndisturbance = 1.0"),
     "[simulation].setpoint", "u = G(1)^-1 (r - w) = -1"),
    ("gain_needs_big_u", add(DTF, "[constraints]\nu = [-0.5, 0.5]\n[simulation]\n"
                                  "setpoint = 1.0"), "[simulation].setpoint",
     "outside [constraints].u"),
    ("mimo_setpoint_outside_y", edit(MIMO, "[simulation]", "[constraints]\ny = [-0.5, 0.5]\n\n"
                                                          "[simulation]"),
     "[simulation].setpoint", "of output 0"),
    ("mimo_setpoint_needs_big_u", edit(MIMO, "[simulation]", "[constraints]\nu = [-0.1, 0.1]\n"
                                                            "\n[simulation]"),
     "[simulation].setpoint", "(input 0)"),
    # --- empty lists and wrong list lengths
    ("num_empty", edit(BASE, "num = [1.0]", "num = []"), "[plant].num", "non-empty"),
    ("den_empty", edit(BASE, "den = [1.0, 1.0]", "den = []"), "[plant].den", "non-empty"),
    ("S_empty", edit(STEP, "S = [0.2, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0, 1.0]", "S = []"),
     "[plant].S", "non-empty"),
    ("mimo_num_empty", edit(MIMO, "num = [[[12.8], [-18.9]], [[6.6], [-19.4]]]", "num = []"),
     "[plant].num", "matrix"),
    ("mimo_channel_empty", edit(MIMO, "[[[12.8]", "[[[]"), "[plant].num[0][0]", "non-empty"),
    ("mimo_ragged", edit(MIMO, "[[6.6], [-19.4]]]", "[[6.6]]]"), "[plant].num",
     "same number of inputs"),
    ("mimo_den_shape", edit(MIMO, "den = [[[16.7, 1], [21.0, 1]], [[10.9, 1], [14.4, 1]]]",
                            "den = [[[16.7, 1], [21.0, 1]]]"), "[plant].den", "same shape"),
    ("lam_empty", edit(BASE, "M = 1", "M = 1\nlam = []"), "[controller].lam", "non-empty"),
    ("lam_wrong_length", edit(BASE, "M = 1", "M = 2\nlam = [1, 2, 3]"), "[controller].lam",
     "one per move (2)"),
    ("gamma_y_wrong_length", edit(BASE, "M = 1", "M = 1\ngamma_y = [1, 2]"),
     "[controller].gamma_y", "one per prediction (8)"),
    ("mimo_lam_wrong_length", edit(MIMO, "lam = 0.1", "lam = [0.1, 0.1, 0.1]"),
     "[controller].lam", "one per input (2)"),
    ("mimo_n_wrong_length", edit(MIMO_DTF, "n = [6, 7]", "n = [6, 7, 8]"), "[model].n",
     "one value per output (2)"),
    ("mimo_model_delay_length", edit(MIMO_DTF, "n = [6, 7]", "n = [6, 7]\ndelay = [0]"),
     "[model].delay", "one value per output (2)"),
    ("mimo_slow_length", edit(MIMO_DTF, "n = [6, 7]", "n = [6, 7]\nslow = [[0.5]]"),
     "[model].slow", "per output (2)"),
    ("mimo_A2_length", edit(MIMO_DTF, "n = [6, 7]", "n = [6, 7]\nslow = {A2 = [[1, -0.5]]}"),
     "[model].slow.A2", "per output (2)"),
    ("setpoint_empty", add(BASE, "[simulation]\nsetpoint = []"), "[simulation].setpoint",
     "non-empty"),
    ("setpoint_longer_than_steps", add(BASE, "[simulation]\nsteps = 3\nsetpoint = [1, 1, 1, 1]"),
     "[simulation].setpoint", "at most steps = 3"),
    ("disturbance_longer_than_steps", add(BASE, "[simulation]\nsteps = 2\n"
                                                "disturbance = [0, 0, 1]"),
     "[simulation].disturbance", "at most steps = 2"),
    ("mimo_setpoint_length", edit(MIMO, "setpoint = [1.0, 0.0]", "setpoint = [1.0, 0.0, 2.0]"),
     "[simulation].setpoint", "one per output"),
    ("mimo_setpoint_row_length", edit(MIMO, "setpoint = [1.0, 0.0]",
                                      "setpoint = [[1.0, 0.0], [1.0]]"),
     "[simulation].setpoint[1]", "2 numbers"),
    ("lp_psi_length", add(BASE, "[lp]\npsi = [1, 2, 3]"), "[lp].psi", "one per prediction (8)"),
    ("slow_fit_mimo", edit(MIMO_DTF, "n = [6, 7]", "n = [6, 7]\nslow = 1"), "[model].slow",
     "SISO"),
    # --- transfer functions
    ("improper_tf", edit(BASE, "num = [1.0]", "num = [1.0, 2.0, 3.0]"), "[plant].num",
     "proper"),
    ("feedthrough_tf", edit(BASE, "num = [1.0]", "num = [2.0, 1.0]"), "[plant].num",
     "strictly proper"),
    ("feedthrough_dtf", edit(DTF, "num = [0, 0.0014, 0.0054]", "num = [0.1, 0.0014]"),
     "[plant].num", "strictly proper"),
    ("feedthrough_mimo", edit(MIMO_DTF, "[[0, 0.1], [0, 0.4]]", "[[0.3, 0.1], [0, 0.4]]"),
     "[plant].num[1][0]", "strictly proper"),
    ("den_leading_zero_tf", edit(BASE, "den = [1.0, 1.0]", "den = [0.0, 1.0, 1.0]"),
     "[plant].den", "non-zero leading coefficient"),
    ("den_leading_zero_dtf", edit(DTF, "den = [1, -1.94, 0.9527]", "den = [0, -1.94, 0.9527]"),
     "[plant].den", "non-zero leading coefficient"),
    ("den_all_zero", edit(BASE, "den = [1.0, 1.0]", "den = [0.0, 0.0]"), "[plant].den",
     "non-zero leading coefficient"),
    ("den_leading_zero_mimo", edit(MIMO, "[[10.9, 1]", "[[0, 1]"), "[plant].den[1][0]",
     "non-zero leading coefficient"),
    ("num_all_zero_tf", edit(BASE, "num = [1.0]", "num = [0.0, 0.0]"), "[plant].num",
     "not all zero"),
    ("num_all_zero_dtf", edit(DTF, "num = [0, 0.0014, 0.0054]", "num = [0, 0, 0]"),
     "[plant].num", "not all zero"),
    ("num_all_zero_mimo", edit(MIMO, "[-19.4]", "[0.0]"), "[plant].num[1][1]",
     "not all zero"),
    ("S_all_zero", edit(STEP, "S = [0.2, 0.5, 0.7, 0.8, 0.9, 0.95, 1.0, 1.0]", "S = [0, 0]"),
     "[plant].S", "not all zero"),
    ("coefficients_overflow", edit(BASE, "num = [1.0]\nden = [1.0, 1.0]",
                                   "num = [1e300]\nden = [1e-300, 1.0]"), "[plant].num",
     "overflow"),
    ("ff_den_leading_zero", add(BASE, "[feedforward]\nnum = [1]\nden = [0, 1]"),
     "[feedforward].den", "non-zero leading coefficient"),
    ("A2_leading_zero", edit(BASE, "n = 8", "n = 8\nslow = {A2 = [0, 1]}"), "[model].slow.A2",
     "non-zero leading coefficient"),
    ("model_sees_no_response", edit(BASE, "Ts = 0.3\n", "Ts = 0.3\ndelay = 1.0\n").replace(
        "n = 8", 'n = 2\ndelay = "none"'), "[model].n", "sees no response"),
    ("mimo_model_sees_no_response", edit(MIMO_DTF, "n = [6, 7]", "n = [6, 1]\ndelay = [0, 0]")
     .replace('channel_kind = "dtf"', 'channel_kind = "dtf"\ndelay = 1'),
     "[model].n", "of output 1 sees no response"),
    ("P_within_dead_time", edit(BASE, "Ts = 0.3\n", "Ts = 0.3\ndelay = 1.0\n").replace(
        "n = 8", 'n = 8\ndelay = "none"').replace("P = 8", "P = 3"), "[controller].P",
     "no prediction responds"),
    ("auto_delay_finds_no_response", edit(DTF, "den = [1, -1.94, 0.9527]",
                                          "den = [1, -1.94, 0.9527]\ndelay = 900"),
     "[model].delay", '"auto" finds no response'),
    # --- magnitudes that overflow the analyses
    ("setpoint_huge", add(BASE, "[simulation]\nsetpoint = 1e300"), "[simulation].setpoint",
     f"<= {MAX_MAGNITUDE:g}"),
    ("disturbance_row_huge", edit(MIMO, "setpoint = [1.0, 0.0]",
                                  "setpoint = [1.0, 0.0]\ndisturbance = [[0, 0], [0, -1e13]]"),
     "[simulation].disturbance[1][1]", f"<= {MAX_MAGNITUDE:g}"),
    ("S_huge", edit(STEP, "S = [0.2,", "S = [1e308,"), "[plant].S[0]", f"<= {MAX_MAGNITUDE:g}"),
    ("slow_pole_huge", edit(BASE, "n = 8", "n = 8\nslow = [0.5, 1e200]"), "[model].slow[1]",
     f"<= {MAX_MAGNITUDE:g}"),
    ("A2_huge", edit(BASE, "n = 8", "n = 8\nslow = {A2 = [1, 1e308]}"), "[model].slow.A2[1]",
     f"<= {MAX_MAGNITUDE:g}"),
    ("mismatch_gain_huge", add(BASE, "[mismatch]\ngain = 1e300"), "[mismatch].gain",
     f"<= {MAX_MAGNITUDE:g}"),
    ("gamma_y_huge", edit(BASE, "M = 1", "M = 3\ngamma_y = 1e308"), "[controller].gamma_y",
     f"<= {MAX_MAGNITUDE:g}"),
    ("lam_list_huge", edit(BASE, "M = 1", "M = 2\nlam = [0.1, 1e13]"), "[controller].lam[1]",
     f"<= {MAX_MAGNITUDE:g}"),
    ("kalman_W_huge", add(BASE, '[observer]\nkind = "kalman"\nW = 1e308'), "[observer].W",
     f"<= {MAX_MAGNITUDE:g}"),
    # --- step data: one Ts (no mismatch possible), hold = false
    ("step_hold_false_too_short", edit(STEP, "Ts = 0.5", "Ts = 0.5\nhold = false")
     + "\n[simulation]\nsteps = 20\n", "[simulation].steps", "only 8 step coefficients"),
    ("step_hold_false_auto_delay", edit(STEP, "Ts = 0.5", "Ts = 0.5\nhold = false"),
     "[plant].S", "n + 202"),
    ("step_hold_false_P_too_long", edit(STEP, "Ts = 0.5", "Ts = 0.5\nhold = false").replace(
        'slow = "dmc"', 'slow = "dmc"\ndelay = "none"').replace("P = 6", "P = 10"),
     "[plant].S", "at least 10 step coefficients"),
    ("step_hold_false_default_run", edit(STEP, "Ts = 0.5", "Ts = 0.5\nhold = false").replace(
        'slow = "dmc"', 'slow = "dmc"\ndelay = "none"') + "\n[mismatch]\ngain = 0.1\n",
     "[plant].S", "default run of 60 steps"),
    ("step_Ts_in_model", edit(STEP, "n = 4", "n = 4\nTs = 0.5"), "[model].Ts", "unknown key"),
    # --- absurd sizes: the cap is named
    ("n_huge", edit(BASE, "n = 8", "n = 5000"), "[model].n", f"at most {MAX_SIZE}"),
    ("P_huge", edit(BASE, "P = 8", "P = 100000000"), "[controller].P", f"at most {MAX_SIZE}"),
    ("M_huge", edit(BASE, "P = 8\nM = 1", f"P = {MAX_SIZE}\nM = {MAX_SIZE + 1}"), "[controller].M",
     f"at most {MAX_SIZE}"),
    ("P_total_mimo", edit(MIMO_DTF, "P = [8, 8]", "P = [600, 600]"), "[controller].P",
     "total over the 2 outputs"),
    ("P_scalar_total_mimo", edit(MIMO, "P = 20", "P = 600"), "[controller].P",
     "2 x 600 = 1200"),
    ("n_total_mimo", edit(MIMO_DTF, "n = [6, 7]", "n = [999, 7]"), "[model].n",
     "total over the 2 outputs"),
    ("dtf_delay_huge", edit(DTF, "den = [1, -1.94, 0.9527]",
                            "den = [1, -1.94, 0.9527]\ndelay = 1000000000"), "[plant].delay",
     f"at most {MAX_SIZE}"),
    ("tf_dead_time_huge", edit(BASE, "Ts = 0.3", "Ts = 0.3\ndelay = 1e6"), "[plant].delay",
     f"at most {MAX_SIZE} samples"),
    ("tiny_Ts_dead_time", edit(BASE, "Ts = 0.3", "Ts = 1e-300\ndelay = 1.0"), "[plant].delay",
     f"at most {MAX_SIZE} samples"),
    ("model_delay_huge", edit(BASE, "n = 8", "n = 8\ndelay = 10000"), "[model].delay",
     f"at most {MAX_SIZE}"),
    ("mismatch_delay_huge", add(BASE, "[mismatch]\ndelay = 9223372036854775807"),
     "[mismatch].delay", f"at most {MAX_SIZE}"),
    ("N_FB_huge", add(BASE, '[observer]\nkind = "nfb"\nN_FB = 3000'), "[observer].N_FB",
     f"at most {MAX_SIZE}"),
    ("N_FF_huge", add(BASE, "[feedforward]\nnum = [1]\nden = [2, 1]\nN_FF = 3000"),
     "[feedforward].N_FF", f"at most {MAX_SIZE}"),
    ("fit_N_huge", edit(BASE, "n = 8", "n = 8\nslow = {fit = 1, N = 100000}"),
     "[model].slow.N", f"at most {MAX_SIZE}"),
    ("fit_order_huge", edit(BASE, "n = 8", "n = 8\nslow = 5000"), "[model].slow.fit",
     f"at most {MAX_SIZE}"),
    ("steps_huge", add(BASE, "[simulation]\nsteps = 10001"), "[simulation].steps",
     "between 1 and 10000"),
    ("mimo_too_many_outputs",
     "[plant]\nkind = \"mimo\"\nchannel_kind = \"dtf\"\n"
     f"num = {[[[0, 1]]] * (MAX_CHANNELS + 1)}\nden = {[[[1, -0.5]]] * (MAX_CHANNELS + 1)}\n"
     "[model]\nn = 2\n[controller]\nP = 2\nM = 1\n", "[plant].num",
     f"at most {MAX_CHANNELS} outputs"),
    # --- [fractional] (ch. 8)
    ("fractional_mimo", add(MIMO, "[fractional]\nM0 = 1\nM1 = 2"), "[fractional]", "SISO"),
    ("fractional_unknown_key", add(BASE, "[fractional]\nalpha = 0.5"), "[fractional].alpha",
     "unknown key"),
    ("fractional_not_table", BASE + "fractional = 1\n", "[controller].fractional",
     "unknown key"),
    ("fractional_M0_zero", add(BASE, "[fractional]\nM0 = 0"), "[fractional].M0",
     "between 1 and P = 8"),
    ("fractional_M0_gt_P", add(BASE, "[fractional]\nM0 = 9\nM1 = 2"), "[fractional].M0",
     "between 1 and P = 8"),
    ("fractional_M1_gt_P1", add(BASE, "[fractional]\nM1 = 5\nP1 = 4"), "[fractional].M1",
     "between 1 and P1 = 4"),
    ("fractional_M0_eq_M1", add(BASE, "[fractional]\nM0 = 2\nM1 = 2"), "[fractional].M1",
     "M1 != M0"),
    ("fractional_default_M1_too_big", edit(BASE, "M = 1", "M = 8") + "\n[fractional]\n",
     "[fractional].M1", "M0 + 1 = 9 exceeds P1 = 8"),
    ("fractional_M0_float", add(BASE, "[fractional]\nM0 = 1.0"), "[fractional].M0",
     "control horizon"),
    ("fractional_M1_bool", add(BASE, "[fractional]\nM1 = true"), "[fractional].M1",
     "got true"),
    ("fractional_lam1_negative", add(BASE, "[fractional]\nlam1 = -1"), "[fractional].lam1",
     ">= 0"),
    ("fractional_lam1_length", add(BASE, "[fractional]\nM1 = 3\nlam1 = [1, 2]"),
     "[fractional].lam1", "one per move (3)"),
    ("fractional_lam_default_misfit", edit(BASE, "M = 1", "M = 2\nlam = [0.1, 0.2]")
     + "\n[fractional]\n", "[fractional].lam1", "does not fit M1 = 3"),
    ("fractional_P1_zero", add(BASE, "[fractional]\nP1 = 0"), "[fractional].P1", ">= 1"),
    ("fractional_P1_huge", add(BASE, "[fractional]\nP1 = 5000"), "[fractional].P1",
     f"at most {MAX_SIZE}"),
    ("fractional_P1_gamma_y", edit(BASE, "M = 1", "M = 1\ngamma_y = [1, 1, 1, 1, 1, 1, 1, 2]")
     + "\n[fractional]\nP1 = 10\n", "[fractional].P1", "per-prediction"),
    ("fractional_alphas_one", add(BASE, "[fractional]\nalphas = 1"), "[fractional].alphas",
     "between 2 and 1001"),
    ("fractional_alphas_huge", add(BASE, "[fractional]\nalphas = 1002"), "[fractional].alphas",
     "between 2 and 1001"),
    ("fractional_alphas_float", add(BASE, "[fractional]\nalphas = 21.0"),
     "[fractional].alphas", "grid points"),
    ("fractional_alphas_list", add(BASE, "[fractional]\nalphas = [0, 0.5, 1]"),
     "[fractional].alphas", "grid points"),
]


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_case_ids_are_unique():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("name,text,field,expected", CASES, ids=[c[0] for c in CASES])
def test_malformed_document(tmp_path, capsys, monkeypatch, name, text, field, expected):
    """The message starts with the file, then names the field; the CLI exits 2, one line."""
    monkeypatch.delenv("WORKBENCH_TRACEBACK", raising=False)
    path = _write(tmp_path, name, text)
    with pytest.raises(WorkbenchError) as info:
        parse(load_toml(path), str(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}: {field}"), msg
    assert expected in msg, msg
    assert "\n" not in msg, msg
    assert any(w in msg for w in ("expected", "missing", "unknown")), msg
    capsys.readouterr()
    assert main(["review", str(path)]) == 2
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out
    lines = err.strip().splitlines()
    assert lines == [f"workbench: error: {msg}"], err


def test_compare_exits_2_too(tmp_path, capsys):
    """``workbench compare`` reads the same schema: the same message, exit 2."""
    path = _write(tmp_path, "cmp", add(BASE, "[constraints]\ndu = [0.1, 0.5]"))
    assert main(["compare", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"workbench: error: {path}: [constraints].du: ")
    assert "Traceback" not in err


# --------------------------------------------------------------------------- valid documents
def test_examples_still_parse():
    for path in EXAMPLES:
        spec = parse(load_toml(path), str(path))
        assert spec.fractional is None
    spec = parse(load_toml(ROOT / "examples" / "PLANT.toml"))
    assert (spec.P, spec.M, spec.lam, spec.Ts) == (8, 1, 0.0, 0.3)
    assert spec.constraints["u"] == {"form": "pair", "lo": -2.0, "hi": 2.0}
    assert spec.simulation == {"steps": 60, "setpoint": 1.0, "disturbance": 0.0}


@pytest.mark.parametrize("text", [
    # integers where reals are fine
    edit(BASE, "Ts = 0.3", "Ts = 1").replace("den = [1.0, 1.0]", "den = [1, 1]"),
    edit(BASE, "M = 1", "M = 1\nlam = 0\ngamma_y = 2"),
    add(BASE, "[simulation]\nsetpoint = 1\ndisturbance = 0"),
    # an unstable plant and an unstable design are findings, not errors
    edit(DTF, "den = [1, -1.94, 0.9527]", "den = [1, -1.5]"),
    edit(DTF, "M = 2", "M = 20"),
    edit(BASE, "den = [1.0, 1.0]", "den = [1.0, -1.0]"),
    # an integrating plant: the steady input is not checked against u
    edit(BASE, "den = [1.0, 1.0]", "den = [1.0, 0.0]")
    + "\n[constraints]\nu = [-0.5, 0.5]\n[simulation]\nsetpoint = 1.0\n",
    # bounds that the steady state meets, infinite bounds, per-step bounds
    add(BASE, "[constraints]\ndu = [-0.5, 0.5]\nu = [-1.0, 1.0]\ny = [-inf, 1.0]\n"
              "[simulation]\nsetpoint = 1.0"),
    add(BASE, "[constraints]\ny = " + json.dumps([[-3, 3]] * 4 + [[-1, 1]] * 4)
              + "\n[simulation]\nsetpoint = [2.0, 0.5]"),
    # later per-step bounds only shape the plan: the first step's bounds are what the
    # steady state must meet (u_ss = 1 in [-2, 2]; y = 0.5 in [0, 1])
    edit(BASE, "M = 1", "M = 3") + "\n[constraints]\nu = [[-2, 2], [-1, 1], [-0.5, 0.5]]\n"
    "y = " + json.dumps([[0, 1]] * 4 + [[2, 3]] * 4) + "\n[simulation]\nsetpoint = 0.5\n",
    # [constraints] without [simulation]: no setpoint to check
    add(BASE, "[constraints]\ny = [-0.5, 0.5]\nu = [-0.1, 0.1]"),
    # an empty slow-pole list is A2 = 1 (as slow = "dmc")
    edit(BASE, "n = 8", "n = 8\nslow = []"),
    # the Wood-Berry column with bounds its steady state meets (u_ss = [0.157, 0.053])
    edit(MIMO, "[simulation]", "[constraints]\nu = [-0.2, 0.2]\ny = [-1.2, 1.2]\n\n[simulation]"),
    # step data: Ts is the data's own; hold = false with a short enough run
    edit(STEP, "Ts = 0.5", "Ts = 0.5\nhold = false").replace('slow = "dmc"',
                                                            'slow = "dmc"\ndelay = "none"')
    + "\n[simulation]\nsteps = 8\n",
], ids=["ints_for_floats", "int_weights", "int_signals", "unstable_plant", "unstable_design",
        "unstable_tf", "integrator", "bounds_met", "per_step_y", "per_step_later_steps",
        "no_simulation",
        "empty_slow", "woodberry", "step_hold_false"])
def test_valid_documents_parse(text):
    spec = parse(tomllib.loads(text), "ok.toml")
    assert isinstance(spec, Spec)
    assert isinstance(spec.Ts, float)


def test_step_data_ts_is_consistent():
    """Step data carry one Ts ([plant].Ts): the spec and the plant agree, so no mismatch."""
    spec = parse(tomllib.loads(STEP), "s.toml")
    assert spec.Ts == spec.plant.Ts == 0.5
    assert spec.plant.step(10, spec.Ts).shape == (10,)


# --------------------------------------------------------------------------- [fractional]
def test_fractional_defaults():
    spec = parse(tomllib.loads(add(BASE, "[fractional]")), "f.toml")
    assert spec.fractional == {"M0": 1, "M1": 2, "P0": 8, "P1": 8, "lam0": 0.0, "lam1": 0.0,
                               "alphas": 21, "eta": None, "window": 1}


def test_fractional_defaults_follow_the_controller():
    text = edit(BASE, "M = 1", "M = 3\nlam = 0.5") + "\n[fractional]\nP1 = 12\n"
    f = parse(tomllib.loads(text), "f.toml").fractional
    assert (f["M0"], f["M1"], f["P1"], f["lam0"], f["lam1"]) == (3, 4, 12, 0.5, 0.5)
    # a per-move lam list is the default for the bounding design of the same M
    text = edit(BASE, "M = 1", "M = 2\nlam = [0.1, 0.2]") + "\n[fractional]\nM1 = 1\nlam1 = 0.3\n"
    f = parse(tomllib.loads(text), "f.toml").fractional
    assert (f["M0"], f["lam0"], f["M1"], f["lam1"]) == (2, [0.1, 0.2], 1, 0.3)


def test_fractional_explicit_values():
    text = add(BASE, "[fractional]\nM0 = 3\nM1 = 1\nlam0 = 0.1\nlam1 = [0]\nP1 = 6\nalphas = 2")
    f = parse(tomllib.loads(text), "f.toml").fractional
    assert f == {"M0": 3, "M1": 1, "P0": 8, "P1": 6, "lam0": 0.1, "lam1": [0.0], "alphas": 2,
                 "eta": None, "window": 1}


@pytest.mark.parametrize("body, field", [
    ("eta = -0.1", "[fractional].eta"), ("eta = nan", "[fractional].eta"),
    ("eta = true", "[fractional].eta"), ("eta = 0.2\nwindow = 0", "[fractional].window"),
    ("window = 2", "[fractional].window"),
])
def test_fractional_eta_and_window_are_validated(body, field):
    with pytest.raises(WorkbenchError, match=re.escape(field)):
        parse(tomllib.loads(add(BASE, "[fractional]\n" + body)), "f.toml")


# --------------------------------------------------------------------------- fuzz: grammar
FINITE = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)
POS = st.floats(0.05, 5.0, allow_nan=False, allow_infinity=False)


@st.composite
def siso_plant(draw) -> dict:
    kind = draw(st.sampled_from(["tf", "dtf", "step"]))
    gain = draw(st.floats(0.5, 3.0)) * draw(st.sampled_from([1, -1]))
    if kind == "tf":
        tau = draw(POS)
        table = {"kind": "tf", "num": [gain], "den": [tau, 1.0],
                 "Ts": draw(st.sampled_from([0.3, 1, 0.5]))}
        if draw(st.booleans()):
            table["delay"] = draw(st.sampled_from([0, 0.2, 1.0]))
        return table
    if kind == "dtf":
        a = draw(st.floats(-0.95, 0.95))
        table = {"kind": "dtf", "num": [0, gain * (1 - a)], "den": [1, -a]}
        if draw(st.booleans()):
            table["delay"] = draw(st.integers(0, 3))
        if draw(st.booleans()):
            table["Ts"] = draw(st.sampled_from([1, 0.5]))
        return table
    N = draw(st.integers(3, 12))
    a = draw(st.floats(0.1, 0.9))
    return {"kind": "step", "S": [gain * (1 - a ** k) for k in range(1, N + 1)],
            "Ts": draw(st.sampled_from([1.0, 0.5])), "hold": draw(st.booleans())}


@st.composite
def mimo_plant(draw) -> dict:
    ny, nu = draw(st.integers(1, 2)), draw(st.integers(1, 2))
    ck = draw(st.sampled_from(["tf", "dtf"]))
    num, den = [], []
    for i in range(ny):
        num.append([]), den.append([])
        for j in range(nu):
            g = draw(st.floats(0.5, 3.0)) * (1 if i == j else 0.3)
            if ck == "tf":
                num[i].append([g]), den[i].append([draw(POS), 1.0])
            else:
                a = draw(st.floats(0.0, 0.9))
                num[i].append([0, g * (1 - a)]), den[i].append([1, -a])
    table = {"kind": "mimo", "channel_kind": ck, "num": num, "den": den}
    if ck == "tf" or draw(st.booleans()):
        table["Ts"] = draw(st.sampled_from([0.5, 1.0]))
    if draw(st.booleans()):
        table["delay"] = draw(st.integers(0, 2))
    return table


@st.composite
def valid_docs(draw, small: bool = False) -> dict:
    """A PLANT.toml document close to the real schema (mostly valid as drawn)."""
    plant = draw(st.one_of(siso_plant(), mimo_plant()))
    mimo = plant["kind"] == "mimo"
    ny = len(plant["num"]) if mimo else 1
    n = draw(st.integers(1, 5 if small else 12))
    P = draw(st.integers(1, 6 if small else 15))
    M = draw(st.integers(1, min(P, 3)))
    doc: dict = {"plant": plant, "model": {"n": n}, "controller": {"P": P, "M": M}}
    if plant["kind"] == "step":
        doc["model"]["slow"] = draw(st.sampled_from(["dmc", [0.5], {"A2": [1, -0.5]}, 1,
                                                     {"fit": 1, "method": "ee"}]))
    elif mimo:
        doc["model"]["slow"] = draw(st.sampled_from(["exact", "dmc"]))
    elif draw(st.booleans()):
        doc["model"]["slow"] = draw(st.sampled_from(
            ["exact", "dmc", [0.5], [[0.5, 0.2], [0.5, -0.2]], {"A2": [1, -0.5]},
             {"fit": 1, "method": "oe", "N": 40}]))
    if draw(st.booleans()):
        doc["model"]["delay"] = draw(st.sampled_from(["auto", "none", 0, 1]))
    if draw(st.booleans()):
        per_move = st.lists(POS, min_size=M, max_size=M)
        doc["controller"]["lam"] = draw(st.one_of(POS, st.just(0), *([] if mimo else [per_move])))
    if draw(st.booleans()):
        doc["controller"]["gamma_y"] = draw(POS)
    if draw(st.booleans()):
        doc["observer"] = draw(st.sampled_from([
            {"kind": "dmc"}, {"kind": "deadbeat"}, {"kind": "beta", "beta": 0.5},
            {"kind": "kalman", "W": 1.0, "V": 2}, {"kind": "nfb", "N_FB": 2},
            {"kind": "lee_morari", "f": 0.3}, {"kind": "none"}, {"kind": "dmc", "beta": 0.2}]))
    if draw(st.booleans()):
        bounds = {"du": [-1.0, 1.0], "u": [-10.0, 10.0], "y": [-10, 10]}
        keys = draw(st.lists(st.sampled_from(sorted(bounds)), min_size=1, unique=True))
        doc["constraints"] = {k: bounds[k] for k in keys}
        if "u" in keys and draw(st.booleans()):
            doc["constraints"]["u"] = [[-10.0, 10.0]] * M
    if draw(st.booleans()):
        doc["mismatch"] = {"gain": draw(st.floats(-0.5, 0.5)), "delay": draw(st.integers(0, 2))}
    if draw(st.booleans()):
        steps = draw(st.integers(1, 30 if small else 80))
        sp = draw(st.one_of(FINITE.map(lambda x: x / 5),
                            st.lists(FINITE.map(lambda x: x / 5), min_size=1,
                                     max_size=min(steps, 4))))
        if mimo and isinstance(sp, list):
            sp = [[v] * ny for v in sp]
        doc["simulation"] = {"steps": steps, "setpoint": sp}
        if draw(st.booleans()):
            doc["simulation"]["disturbance"] = draw(FINITE.map(lambda x: x / 10))
    if not mimo and draw(st.booleans()):
        doc["feedforward"] = {"num": [1.0], "den": [draw(POS), 1.0], "N_FF": 2, "gamma": 0.01}
    if draw(st.booleans()):
        doc["qp"] = {"plugin": "daqp"}
    if draw(st.booleans()):
        doc["lp"] = {"psi": 1.0}
    if not mimo and draw(st.booleans()):
        frac = {}
        for key, value in (("M0", M), ("M1", M + 1), ("P1", P + 1), ("lam0", 0.1),
                           ("alphas", 5)):
            if draw(st.booleans()):
                frac[key] = value
        doc["fractional"] = frac
    return doc


@settings(derandomize=True, max_examples=60, deadline=None)
@given(plant=st.one_of(siso_plant(), mimo_plant()))
def test_first_response_matches_the_step_data(plant):
    """The "auto"-delay check predicts where each output's response starts (tf: after the
    dead time; dtf: delay + leading zeros of num; step: first non-zero datum), exactly."""
    rd = _Reader("p.toml")
    try:
        info = _parse_plant(rd, _Table(rd, "plant", plant))
    except WorkbenchError:
        return  # e.g. a drawn dtf with feed-through
    N = len(plant["S"]) if plant["kind"] == "step" else 40
    S = np.asarray(info["plant"].step(N, info["Ts"])).reshape(N, info["plant"].ny, -1)
    exact = [int(np.flatnonzero(np.any(S[:, i, :] != 0, axis=1))[0]) + 1
             for i in range(S.shape[1])]
    assert _first_response(info) == exact


BAD_VALUES = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, -1, 0, -0.5, 0.0, 10 ** 9, 2 ** 63 - 1,
                     -(2 ** 63), 1e308, -1e308, 1e-308, 5e-324, True, False, "x", "",
                     "exact", "auto", [], [math.nan], [[]], [[1, 2], [3]], {}, {"x": 1},
                     [1, "a"], [True], [0, 0], [0.0, 1.0], [1e300, 1e-300], 8.0, 3,
                     datetime.date(1997, 5, 1), datetime.time(7, 32),
                     datetime.datetime(1997, 5, 1, 7, 32, tzinfo=datetime.UTC)]),
    st.integers(-10 ** 6, 10 ** 6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=4),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3),
).map(copy.deepcopy)  # a fresh object: later mutations must not edit the strategy's constants
KEYS = st.sampled_from(["kind", "num", "den", "Ts", "delay", "S", "hold", "n", "slow", "P",
                        "M", "lam", "gamma_y", "beta", "du", "u", "y", "gain", "steps",
                        "setpoint", "disturbance", "M0", "M1", "P1", "alphas", "psi", "fit",
                        "A2", "extra", "a\nb", "x y", ""])
TABLE_NAMES = st.sampled_from(["plant", "model", "controller", "observer", "constraints",
                               "simulation", "fractional", "mismatch", "lp", "qp",
                               "feedforward", "plant2", "Simulation"])


def _nodes(obj, path=()):
    """Every (path, value) of a nested dict/list document."""
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _nodes(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _nodes(v, (*path, i))


def _set(doc, path, value):
    node = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value


def _variants(value, draw):
    """A type change of a valid value: int <-> float, number -> bool/str/list, list -> item."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int):
        return draw(st.sampled_from([float(value), str(value), [value], value == 1, -value,
                                     value * 10 ** 6]))
    if isinstance(value, float):
        return draw(st.sampled_from([int(value) if math.isfinite(value) else 0, str(value),
                                     [value], bool(value), -value, value * 1e300,
                                     value * 1e-300]))
    if isinstance(value, list):
        if not value:
            return 0
        return draw(st.sampled_from([value[0], value[:-1], value + value[-1:], [value],
                                     list(reversed(value)), value * 3]))
    if isinstance(value, str):
        return draw(st.sampled_from([value.upper(), value + "x", [value], 1]))
    if isinstance(value, dict):
        return draw(st.sampled_from([list(value.values()), 1, "table", {}]))
    return None


@st.composite
def mutated_docs(draw, small: bool = False) -> dict:
    """A valid document with 0-3 mutations: dropped keys, type changes, bad values
    (nan, inf, negative, huge, booleans, strings, empty lists), unknown keys/tables."""
    doc = copy.deepcopy(draw(valid_docs(small=small)))
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(["drop", "bad", "variant", "unknown_key", "unknown_table",
                                   "drop_table", "nest"]))
        nodes = [(p, v) for p, v in _nodes(doc) if p]
        if op == "unknown_table":
            doc[draw(TABLE_NAMES)] = draw(st.one_of(st.just({}), st.dictionaries(KEYS, BAD_VALUES,
                                                                                 max_size=2)))
            continue
        if op == "drop_table" and doc:
            del doc[draw(st.sampled_from(sorted(doc)))]
            continue
        if not nodes:
            continue
        path, value = draw(st.sampled_from(nodes))
        if op == "drop":
            parent = doc
            for p in path[:-1]:
                parent = parent[p]
            del parent[path[-1]]
        elif op == "bad":
            _set(doc, path, draw(BAD_VALUES))
        elif op == "variant":
            _set(doc, path, _variants(value, draw))
        elif op == "unknown_key":
            tables = [v for p, v in _nodes(doc) if isinstance(v, dict)]
            nested = [v for p, v in _nodes(doc) if isinstance(v, dict) and len(p) > 1]
            table = draw(st.sampled_from(nested if nested and draw(st.booleans()) else tables))
            table[draw(KEYS)] = draw(BAD_VALUES)
        elif op == "nest":
            _set(doc, path, {"A2": value} if draw(st.booleans()) else [value, value])
    return doc


def _check_parse(doc: dict) -> Spec | None:
    """parse() returns a Spec or raises a one-line WorkbenchError naming the file."""
    try:
        spec = parse(doc, "fuzz.toml")
    except WorkbenchError as exc:
        msg = str(exc)
        assert msg.startswith("fuzz.toml: "), msg
        assert "\n" not in msg and "\r" not in msg, msg
        return None
    assert isinstance(spec, Spec)
    return spec


# The fuzz budget: derandomized, so the same documents every run (500 took about 4 s of CPU;
# 1500 took 30 s).  The planted-bug tests below run at this same budget, so they show that it
# is enough to reach each fault the parser guards against.  700: with MAX_SIZE lowered to
# 1000 (issue 14 item 7) the derandomized sequence changed and 500 no longer reached the
# unknown nested key; 700 reaches all three.
FUZZ_EXAMPLES = 700


@settings(derandomize=True, max_examples=FUZZ_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated_docs())
def test_fuzz_parse_returns_a_spec_or_raises_workbench_error(doc):
    _check_parse(doc)


def _planted_missing_key(doc):
    return doc["controller"]["P"] + 0  # KeyError / TypeError once P or its table is gone


def _planted_nan(doc):
    for path, v in _nodes(doc):
        if path[:1] != ("constraints",) and isinstance(v, float) and not math.isfinite(v):
            int(v)  # ValueError / OverflowError: a parser that forgot an isfinite check


def _planted_unknown_nested_key(doc):
    slow = doc.get("model", {}).get("slow") if isinstance(doc.get("model"), dict) else None
    if isinstance(slow, dict):
        for key in slow:  # KeyError: a nested table read without checking its keys
            {"A2": 0, "fit": 0, "method": 0, "N": 0}[key]


@pytest.mark.parametrize("bug", [_planted_missing_key, _planted_nan,
                                 _planted_unknown_nested_key])
def test_fuzz_finds_a_planted_bug(bug):
    """The grammar reaches the faults the parser guards against: a parse() that crashes on a
    dropped key, a nan or an unknown nested key is caught by the fuzz property."""
    def broken(doc):
        bug(doc)
        _check_parse(doc)

    prop = settings(max_examples=FUZZ_EXAMPLES, derandomize=True, deadline=None, database=None,
                    phases=[Phase.generate],
                    suppress_health_check=[HealthCheck.too_slow])(given(mutated_docs())(broken))
    with pytest.raises((KeyError, TypeError, ValueError, OverflowError)) as info:
        prop()
    assert not isinstance(info.value, WorkbenchError)


@settings(derandomize=True, max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(valid_docs())
def test_fuzz_unmutated_documents_mostly_parse(doc):
    """The grammar is close to the schema: an unmutated document is (nearly always) valid;
    when it is not, the reason is one the grammar does not steer clear of: a steady state
    outside the drawn bounds, a dead time beyond n or P with delay = "none", hold = false
    step data shorter than the review reads, or fractional horizons that do not fit."""
    try:
        parse(doc, "fuzz.toml")
    except WorkbenchError as exc:
        msg = str(exc)
        assert any(w in msg for w in ("steady", "[fractional]", "[simulation].steps",
                                      "sees no response", "no prediction responds",
                                      "hold = false")), msg


# --------------------------------------------------------------------------- fuzz: the CLI
def _toml_string(v: str) -> str:
    """A TOML basic string (JSON's escapes, raw non-ASCII, DEL escaped as TOML wants)."""
    return json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_string(k)} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(doc: dict) -> str:
    """A document of the fuzz grammar as TOML text (tables last, values inline)."""
    head = [f"{_toml_string(k)} = {_toml_value(v)}" for k, v in doc.items()
            if not isinstance(v, dict)]
    body = []
    for k, v in doc.items():
        if isinstance(v, dict):
            body.append(f"[{_toml_string(k)}]")
            body += [f"{_toml_string(kk)} = {_toml_value(x)}" for kk, x in v.items()]
    return "\n".join(head + body) + "\n"


@settings(derandomize=True, max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated_docs(small=True))
def test_to_toml_round_trips(doc):
    """The CLI fuzz writes what the parse fuzz checks (nan compares as the string "nan")."""
    def canon(d):
        return json.dumps(d, sort_keys=True, default=str).replace("NaN", '"nan"')

    assert canon(tomllib.loads(to_toml(doc))) == canon(doc)


CLI_BUDGET_S = 20.0


@settings(derandomize=True, max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(doc=st.one_of(valid_docs(small=True), mutated_docs(small=True)))
def test_fuzz_cli_review_exits_0_or_2_without_traceback(tmp_path, capsys, monkeypatch, doc):
    """``workbench review`` on fuzzed files: exit 0 (reviewed), 2 (one line naming the
    file) or 1 for a solver failure only, never a traceback.  Analyses run for valid
    documents (about half of those drawn: unmutated documents are drawn as often as
    mutated ones), so the sample is small."""
    monkeypatch.delenv("WORKBENCH_TRACEBACK", raising=False)
    path = tmp_path / "fuzz.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    capsys.readouterr()
    t0 = time.perf_counter()
    code = main(["review", str(path)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "Traceback" not in out
    last = err.strip().splitlines()[-1] if err.strip() else ""
    if code == 1:
        # exit 1 is for a solver that could not finish (DESIGN.md), not for a Python error
        # escaping the analyses of a document that parse() accepted
        escaped = re.match(r"workbench: failed: (\w+): ", last)
        assert escaped is None or escaped.group(1) == "SolverError", err
    else:
        assert code in (0, 2), err
    if code == 2:
        assert last.startswith(f"workbench: error: {path}: "), err
        assert sum(line.startswith("workbench: error:") for line in err.splitlines()) == 1, err
    assert time.perf_counter() - t0 < CLI_BUDGET_S
