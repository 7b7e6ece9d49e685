"""Fabrication: the leg segments of a design as printable parts (the template, the solids, the
bill of materials, the staged files of export-parts), the assembly check, and the as-built
record of what the workshop made.

May import: the base modules, coadapt_lab.robots, coadapt_lab.episodes and coadapt_lab.project.
"""
