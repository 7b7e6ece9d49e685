"""Simulated studies: many seeded co-adaptations of one robot run on Ray, their status and
their comparison report.

May import: everything but coadapt_lab.cli.
"""
