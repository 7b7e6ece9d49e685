"""Learning: Soft Actor-Critic (its networks, the fused and compiled update), the replay buffers,
checkpoints, the learner that trains a project's networks on its episodes, and the exported
policy a lab's own controller runs.

May import: the base modules, coadapt_lab.robots, coadapt_lab.episodes and coadapt_lab.project.
"""
