"""Episodes: one trial's data as a value (observations, actions, base poses, rewards), its
file formats (.npz, CSV) and resampling to the project's control rate.

May import: the base modules and coadapt_lab.robots.
"""
