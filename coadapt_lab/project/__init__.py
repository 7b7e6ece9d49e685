"""The project directory: its configuration (coadapt.toml), the SQLite store of designs and
episodes, and the directory itself (init, open, the writer lock, crash debris).

May import: the base modules, coadapt_lab.robots and coadapt_lab.episodes.
"""
