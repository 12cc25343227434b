"""Evaluation (import name ``astsmc_eval``): policy specs and model loading, the leaderboard,
the paper's reproduction, the analysis tools and the shipped models.
"""
