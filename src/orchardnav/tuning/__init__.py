"""Tuning: a randomized scenario family, the objective, and Optuna studies
(``orchardnav tune``, docs/tuning.md). Optuna is imported only inside :mod:`.study`."""
