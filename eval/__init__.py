"""Evaluation: the paper's reproduction, the leaderboard and a demo."""
