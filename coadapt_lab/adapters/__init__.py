"""Hardware adapters: the only way the tool talks to a robot (simulated or real)."""
