"""Localization integrity: decide go / slow / stop from what the estimator knows."""
