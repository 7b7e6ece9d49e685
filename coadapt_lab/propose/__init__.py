"""What design comes next: the Q-objective over designs and the optimisers that search it."""
