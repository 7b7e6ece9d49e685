"""Trials on a robot and what follows each: the checklist before a real trial, ingesting
episodes (from an adapter or from files) into the store and training on them, quarantining a
bad one, and the main job (`run`): trials, training and proposals until the budget is spent.

May import: everything below it (base, robots, episodes, project, adapters, learn, propose,
fabrication, review).
"""
