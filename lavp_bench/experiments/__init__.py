"""Experiments, one module each: ``reproduce paper`` (:mod:`.paper`), ``bench scale`` (:mod:`.scale`),
``bench tsppd`` (:mod:`.tsppd`), ``bench literature`` (:mod:`.literature`), ``bench exact`` (:mod:`.exact`), ``bench city`` (:mod:`.city`) and ``bench spotnet``
(:mod:`.spotnet`, imported by its command only: it loads torch); what the benchmarks share is in
:mod:`.common`. Statistics, plots and report headers come from :mod:`lavp_bench.reports`."""

from lavp_bench.experiments.city import city_plan, run_city_gap
from lavp_bench.experiments.common import (
                                           DEFAULT_CITY,
                                           DEFAULT_MAP,
                                           DEFAULT_SIZE_MAP,
                                           DEFAULT_TSPPD,
                                           DLACO_BIG_MAP,
                                           DLACO_OCTILE_BIG_MAP,
                                           DLACO_SEQUENCING,
                                           FAMILIES,
                                           BenchResult,
                                           crop_center,
                                           setting_label,
                                           with_overrides,
)
from lavp_bench.experiments.exact import EXACT_FULL, EXACT_QUICK, ExactBenchConfig, exact_plan, run_exact_bench
from lavp_bench.experiments.literature import (
                                           LITERATURE_FULL,
                                           LITERATURE_QUICK,
                                           LiteratureConfig,
                                           literature_plan,
                                           run_literature,
)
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
from lavp_bench.reports.stats import growth_exponent

__all__ = [
    "BenchResult", "DEFAULT_CITY", "DEFAULT_MAP", "DEFAULT_SIZE_MAP", "DEFAULT_TSPPD", "DLACO_BIG_MAP",
    "DLACO_OCTILE_BIG_MAP", "DLACO_SEQUENCING", "EXACT_FULL", "EXACT_QUICK", "ExactBenchConfig", "FAMILIES", "SCALE_FULL", "SCALE_QUICK", "TSPPD_FULL", "TSPPD_QUICK",
    "ScaleConfig", "TsppdConfig", "city_plan", "crop_center", "exact_plan", "dp_probe", "growth_exponent", "run_city_gap",
    "run_exact_bench", "run_scale", "run_tsppd", "scale_plan", "setting_label", "size_instances", "tsppd_plan", "users_instances",
    "with_overrides", "LITERATURE_FULL", "LITERATURE_QUICK", "LiteratureConfig", "literature_plan", "run_literature",
]
