"""Robots: what a robot is, independent of any project or trial. The robot description
(hardware/<robot>/robot.toml) parsed and checked, the model of one design (links, joints, masses,
kinematics), the design space, the task (reward and falls from base poses), the actuator model,
URDF and meshes, the scripted gaits, the support check and the observation vector.

May import: the base modules (coadapt_lab.errors, files, resources) only.
"""
