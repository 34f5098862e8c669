"""Campaigns of many runs: sweep plans, executors, runs.csv, summary.json, batched physics."""
