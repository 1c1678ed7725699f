"""Leaderboard task files (``formation_marl.leaderboard.tasks``)."""
