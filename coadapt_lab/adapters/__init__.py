"""Hardware adapters: the only way the tool talks to a robot (simulated or real). The adapter
interface, the registry of installed adapters and pose sources, the PyBullet simulation and its
Gymnasium environment, the HEBI Daisy adapter, the rollout of one episode on any adapter, and
the checks an adapter must pass.

May import: the base modules, coadapt_lab.robots, coadapt_lab.episodes and coadapt_lab.project.
"""
