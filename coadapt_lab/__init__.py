"""coadapt-lab: co-adapt a legged robot's body and controller, one physical prototype at a time."""

__version__ = "0.1.0"
