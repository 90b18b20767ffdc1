"""Campaigns (beyond the paper): scenario families, baselines and the optimal
reference, run in parallel (`pfs-drake campaign`).

spec       typed YAML campaign specs (`load_campaign`)
families   the scenario generators (paths, nominal plans, obstacles)
reference  the optimal reference: earliest collision-free arrival (s-t search)
runner     one task per scenario, process pool or Dask, results.csv, resume
report     summary.json, summary.md and the figures
"""
