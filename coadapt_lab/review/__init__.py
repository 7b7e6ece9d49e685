"""Reviewing what happened: the rerun recordings of episodes, proposals and comparisons, their
layouts, and the project report.

May import: everything below the trials (base, robots, episodes, project, adapters, learn,
propose, fabrication).
"""
