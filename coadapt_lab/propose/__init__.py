"""What design comes next: the schedule, the Q-objective over designs and the optimisers that
search it, the simulation baseline and the exploration designs.

May import: the base modules, coadapt_lab.robots, episodes, project, adapters and learn.
"""
