"""Analysis tools, one module each, run as ``astsmc-analysis TOOL`` (:mod:`astsmc_eval.analysis.cli`)."""
