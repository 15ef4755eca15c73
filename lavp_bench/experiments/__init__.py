"""Experiments, one module each: ``reproduce paper`` (:mod:`.paper`), ``bench scale`` (:mod:`.scale`),
``bench tsppd`` (:mod:`.tsppd`), ``bench exact`` (:mod:`.exact`), ``bench city`` (:mod:`.city`) and ``bench spotnet``
(:mod:`.spotnet`, imported by its command only: it loads torch). The ``bench`` ones run through one driver
(:mod:`.driver`: an :class:`~.driver.Experiment` says instances, plan and reports); their shared solver
presets are in :mod:`.presets`. Statistics, tables, plots and report headers come from :mod:`lavp_bench.reports`."""

from lavp_bench.experiments.city import city_plan, run_city_gap
from lavp_bench.experiments.driver import BenchResult, Experiment, run_experiment
from lavp_bench.experiments.exact import EXACT_FULL, EXACT_QUICK, ExactBenchConfig, exact_plan, run_exact_bench
from lavp_bench.experiments.scale import (
    SCALE_FULL,
    SCALE_QUICK,
    ScaleConfig,
    dp_probe,
    run_scale,
    scale_plan,
    size_instances,
    users_instances,
)
from lavp_bench.experiments.tsppd import TSPPD_FULL, TSPPD_QUICK, TsppdConfig, run_tsppd, tsppd_plan

__all__ = [
    "BenchResult", "EXACT_FULL", "EXACT_QUICK", "ExactBenchConfig", "Experiment", "SCALE_FULL", "SCALE_QUICK",
    "TSPPD_FULL", "TSPPD_QUICK", "ScaleConfig", "TsppdConfig", "city_plan", "exact_plan", "run_city_gap",
    "dp_probe", "run_exact_bench", "run_experiment", "run_scale", "run_tsppd", "scale_plan", "size_instances",
    "tsppd_plan", "users_instances",
]
