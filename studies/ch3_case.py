"""The chapter-3 identification experiment, shared by the ch3 studies (not a study itself).

Thesis sec. 3.6: the process 1/((s+1)(3s+1)(5s+1)), Ts = 1, excited by "a PRBS
signal sequence"; a first-order slow model (nr = 1).  The thesis states neither
the PRBS (amplitude, clock period, length), nor the noise level of Figs. 3.3 and
3.5, nor the measurement-noise variance of its EKF.  The settings below are the
workbench's, chosen before looking at any result and stated in every item's params:

* PRBS: maximum-length LFSR, levels +-1, each bit held HOLD = 5 samples (the
  dominant time constant), N = 400 samples, phase seed PRBS_SEED;
* noise (Figs. 3.3, 3.5 and the noisy variants): white Gaussian, standard
  deviation NOISE_STD = 0.05 (about 10 % of std(y)), seed NOISE_SEED;
* step-response error: RMS over S_1 .. S_HORIZON, HORIZON = 60 samples (the
  process settles to 1 % in about 30 samples).

DMEKF tunings (sec. 3.5.1; X(0) = y(0) 1, Theta(0) = 0, r(0) = 0.6 throughout):

* THESIS: P0 = diag(I, 100 I, 100) Var(y) as printed for Fig. 3.1, Q = 0, Joseph
  update, R = "honest": the noise variance for noisy data; for noise-free data
  1e-3 Var(y), a stand-in for the output error the first-order slow model leaves
  (same order as, and not below, the converged innovation power that the
  ch3.dmekf study measures, item ch3.dmekf.noisefree.innovation_power).
* STABILISED: THESIS with two changes that make the filter converge for every
  PRBS phase tried (ch3.dmekf robustness table): the AR weight of P0 lowered
  from 100 to 0.1 (100 Var(y) ~ 27 gives r a prior standard deviation of ~5 for
  a pole that lies in (0, 1)) and the stability projection |r| < 1 (Ljung &
  Soederstroem's safeguard for recursive prediction-error estimators).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from studies.cases import THIRD_ORDER
from workbench.identification import Tuning, prbs, simulate_io

#: Sec. 3.6 process (also used in secs. 2.5, 5.3.2, 7.3.1).
PROCESS = THIRD_ORDER
#: Slowest discrete pole, exp(-Ts / 5).
SLOW_POLE = float(np.exp(-1.0 / 5.0))

N = 400
HOLD = 5
AMPLITUDE = 1.0
PRBS_SEED = 0
NOISE_STD = 0.05
NOISE_SEED = 1
HORIZON = 60
NR = 1

THESIS = Tuning(P0=(1.0, 100.0, 100.0), r0=0.6, R_rel=1e-3, joseph=True, project=False)
STABILISED = replace(THESIS, P0=(1.0, 100.0, 0.1), project=True)

TRUE_STEP = PROCESS.step(HORIZON)


def experiment(noisy: bool, prbs_seed: int = PRBS_SEED, noise_seed: int = NOISE_SEED):
    """The identification record (noise-free or with NOISE_STD noise)."""
    u = prbs(N, amplitude=AMPLITUDE, hold=HOLD, seed=prbs_seed)
    return simulate_io(PROCESS, u, noise_std=NOISE_STD if noisy else 0.0,
                       seed=noise_seed if noisy else None)


def tuning_for(base: Tuning, noisy: bool) -> Tuning:
    """``base`` with the honest measurement-noise variance of the record."""
    return replace(base, R=NOISE_STD**2) if noisy else replace(base, R=None)


def rmse(S) -> float:
    """RMS error of S_1 .. S_HORIZON against the true step response."""
    S = np.asarray(S, dtype=float)[:HORIZON]
    with np.errstate(over="ignore", invalid="ignore"):
        err = float(np.sqrt(np.mean((S - TRUE_STEP) ** 2)))
    return err if np.isfinite(err) else float("inf")


def params(noisy: bool, tuning: Tuning | None = None, **extra) -> dict:
    """Item params: the experiment (and tuning) settings."""
    out = {"plant": "1/((s+1)(3s+1)(5s+1))", "Ts": 1.0, "N": N, "prbs": "lfsr",
           "prbs_hold": HOLD, "prbs_amplitude": AMPLITUDE, "prbs_seed": PRBS_SEED,
           "noise_std": NOISE_STD if noisy else 0.0}
    if noisy:
        out["noise_seed"] = NOISE_SEED
    if tuning is not None:
        if tuning.R is None:
            R = f"{tuning.R_rel:g} Var(y)"
        elif noisy and np.isclose(tuning.R, NOISE_STD**2, rtol=1e-12, atol=0):
            R = f"noise variance {NOISE_STD**2:g}"
        else:
            R = tuning.R
        out["tuning"] = {
            "P0": list(tuning.P0), "r0": tuning.r0, "R": R,
            "Q": [tuning.Q_X, tuning.Q_h, tuning.Q_r], "joseph": tuning.joseph,
            "project": tuning.project,
        }
    out.update(extra)
    return out


def tuning_text(t: Tuning, noisy: bool) -> str:
    """One-line statement of a tuning for the study log."""
    R = f"R = sigma^2 = {NOISE_STD**2:g}" if noisy else f"R = {t.R_rel:g} Var(y)"
    return (f"P0 = diag({t.P0[0]:g} I, {t.P0[1]:g} I, {t.P0[2]:g}) Var(y), r(0) = {t.r0}, "
            f"X(0) = y(0) 1, Theta(0) = 0, {R}, Q = 0, "
            f"{'Joseph' if t.joseph else 'standard'} covariance update, "
            f"{'stability projection |r| < 1' if t.project else 'no projection'}")
