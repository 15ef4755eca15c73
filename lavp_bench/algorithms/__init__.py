"""The two layers every solution splits into (DESIGN section 2): the exact path layer
(:mod:`~lavp_bench.algorithms.paths`, and continuous geometry in :mod:`~lavp_bench.algorithms.continuous`)
and the exact sequencing layer (:mod:`~lavp_bench.algorithms.sequencing`)."""
