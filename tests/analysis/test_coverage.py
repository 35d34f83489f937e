"""Coverage of the reported 95 % intervals over many independent runs of one synthetic run.

The run: the default (honestly noisy) device through the emulator, with a scale-factor error
(+2 %, -1.5 %, +0.8 %: non-unit scale factors) and a turn-on bias (sigma 0.05 rad/s, a new
draw per run, read back from the emulator), on a profile of long (1 s) and short (0.2 s)
constant segments, two holds too short to average (80 ms), and a streamed sine (2 s of
commands at 100 Hz, held 4 samples each, on all axes).

Truth per run and axis: scale factor ``1 + s_i`` (the physics' DC gain is 1 within 4e-6,
against a standard error of ~0.02), bias ``b_i``, and the angle random walk
``|1 + s_i| N_phys`` (the error model scales the physical output, noise included;
``N_phys`` = ``figures()["arw_physical_rad_s_rthz"]``).

Criterion: the count of covering intervals, pooled over runs and axes (the axes are
independent devices), lies inside the central 99.9 % region of Binomial(n, 0.95): one of
the three checks (scale factor, bias, ARW) fails by chance with probability <= 0.3 %.
With 3 x 100 intervals the region is 271-296 of 300 (90.3-98.7 %): a true coverage of 90 %
(or 99 %) fails a check with probability 0.53 (0.65), of 93 % only 0.03; what it catches
for sure is a gross miss such as the old rule's ~84 %. (400 further seeds, 1200 intervals
each: scale factor 94.3 %, bias 95.0 %, ARW 94.6 %.) The old rule of the issue (every hold
a segment after a 4.5 ms margin, intervals from the residual scatter) on the same runs must
fail it: the test can fail. The runs are emulated and analysed in two worker processes (this
machine has two cores). With ``pytest -s`` both tests print their counts.
"""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy import stats

from gyro_sim import mcap as rec
from gyro_sim.analysis.loading import RunData
from gyro_sim.analysis.report import analyze_data
from gyro_sim.analysis.scale_factor import detect_segments, fit_axis, segment_means
from gyro_sim.emulator import EmulatorConfig, GyroEmulator
from gyro_sim.runs import profiles

FS = 400.0
N_RUNS = 100
SF_ERROR_PPM = (2.0e4, -1.5e4, 8.0e3)
LEVEL = 0.999  # central region of the binomial count


def _profile() -> np.ndarray:
    """Rest, long and short segments on independent axes, two too-short holds, a streamed sine, long again."""
    rng = np.random.default_rng(np.random.SeedSequence(2020))  # the fixed design of the run
    long_ = rng.uniform(-1.0, 1.0, (6, 3))
    short = rng.uniform(-1.0, 1.0, (6, 3))
    tail = rng.uniform(-1.0, 1.0, (3, 3))
    segs = [(1.0, (0.0, 0.0, 0.0))] + [(1.0, tuple(v)) for v in long_] + [(0.2, tuple(v)) for v in short]
    segs += [(0.08, (0.3, -0.3, 0.3)), (0.08, (-0.3, 0.3, -0.3))]
    head = profiles.piecewise_constant(FS, segs, n_axes=3)
    k = np.arange(200)  # 2 s of commands at 100 Hz, each held 4 output periods
    sine = np.column_stack([0.8 * np.sin(2 * np.pi * f * k / 100.0) for f in (0.7, 1.3, 2.1)])
    return np.concatenate([head, np.repeat(sine, 4, axis=0),
                           profiles.piecewise_constant(FS, [(1.0, tuple(v)) for v in tail], n_axes=3)])


def _truth_and_setup():
    cfg = EmulatorConfig.make(n_axes=3, scale_factor_error_ppm=SF_ERROR_PPM, turn_on_bias_sigma_rad_s=0.05)
    fig = GyroEmulator(cfg, seed=0).figures()
    sf = 1.0 + np.asarray(SF_ERROR_PPM) * 1e-6
    arw = np.abs(sf) * np.asarray(fig["arw_physical_rad_s_rthz"], float)
    return cfg, rec.run_metadata(rec.SOURCE_SYNTH, config=cfg, figures=fig), sf, arw


def _rundata(ref, y, meta):
    return RunData(path="<coverage>", imu_topic="/imu", t_s=np.arange(len(y)) / FS, t0_ns=0, rate=y, fs_hz=FS,
                   axes=[0, 1, 2], reference=ref, reference_topic="/gyro_sim/true_rate", reference_per_sample=True,
                   metadata=meta)


def _one_run(seed: np.random.SeedSequence) -> dict:
    """Emulate and analyse one run; the covering flags per axis and, for the control, the old rule's."""
    cfg, meta, sf, arw = _SETUP
    emu = GyroEmulator(cfg, seed=seed)
    o = emu.run(_PROFILE)
    ref, y, bias = o.true_rate_rad_s, o.rate_rad_s, emu.error_model.turn_on_bias_rad_s
    res = analyze_data(_rundata(ref, y, meta))
    cov = {"scale factor": [], "bias": [], "ARW": [], "old rule": []}
    # the control: the old rule, every hold a segment after a 4.5 ms margin, intervals from the residual scatter
    segs = detect_segments(ref, FS, settle_s=0.0045, min_settled_s=0.005)
    x, m, _, w = segment_means(segs, ref, y)
    for i, ax in enumerate("xyz"):
        f, nm = res["scale_factor"][ax], res["noise_model"][ax]
        cov["scale factor"].append(abs(f["scale_factor"] - sf[i]) <= f["scale_factor_ci95"])
        cov["bias"].append(abs(f["bias_rad_s"] - bias[i]) <= f["bias_ci95_rad_s"])
        cov["ARW"].append(nm["ci_low"] <= arw[i] <= nm["ci_high"])
        old = fit_axis(x, m, w, i)
        cov["old rule"].append(abs(old.scale_factor - sf[i]) <= old.scale_factor_ci95)
    return {"cover": cov, "segments": res["segments"]}


_SETUP = None
_PROFILE = None


@pytest.fixture(scope="module")
def runs():
    """``N_RUNS`` independent runs (seeds spawned from one SeedSequence), two worker processes (fork)."""
    global _SETUP, _PROFILE
    _SETUP, _PROFILE = _truth_and_setup(), _profile()
    seeds = np.random.SeedSequence(20_2026).spawn(N_RUNS)
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("fork")) as pool:
        return list(pool.map(_one_run, seeds, chunksize=5))


def _accepted(k: int, n: int) -> tuple[bool, tuple[int, int]]:
    lo, hi = stats.binom.interval(LEVEL, n, 0.95)
    return lo <= k <= hi, (int(lo), int(hi))


def _count(runs, key):
    flags = [f for r in runs for f in r["cover"][key]]
    return int(sum(flags)), len(flags)


@pytest.mark.slow
def test_scale_factor_bias_and_arw_intervals_cover_the_truth(runs):
    # the run as the analysis sees it: the sine holds and the 80 ms holds are left out, with their reasons
    seg = runs[0]["segments"]
    assert seg["count"] == 1 + 6 + 6 + 3
    assert seg["excluded"]["transient"]["count"] >= 190 and seg["excluded"]["short"]["count"] == 2
    assert seg["settle_s"] >= seg["device_settling_time_s"] > 0.03
    counts = {k: _count(runs, k) for k in ("scale factor", "bias", "ARW")}
    report = {k: f"{v[0]}/{v[1]} = {100 * v[0] / v[1]:.1f} %" for k, v in counts.items()}
    print(f"\ncoverage over {N_RUNS} seeds x 3 axes: {report}; accepted {LEVEL:.1%} binomial region "
          f"{_accepted(0, counts['bias'][1])[1]}")  # shown with pytest -s
    for k, (v, n) in counts.items():
        ok, region = _accepted(v, n)
        assert ok, f"{k}: {v}/{n} intervals cover the truth, outside the {LEVEL:.1%} region {region}: {report}"


@pytest.mark.slow
def test_the_old_segment_rule_fails_the_same_criterion(runs):
    """The negative control: every hold a segment after 4.5 ms, intervals from the residual scatter (the rule of
    the issue): the lagging transients bias the means and the intervals miss the truth far too often."""
    k, n = _count(runs, "old rule")
    ok, region = _accepted(k, n)
    print(f"\nold rule: {k}/{n} = {100 * k / n:.1f} % cover, region {region}")  # shown with pytest -s
    assert not ok and k < region[0], (k, n, region)
