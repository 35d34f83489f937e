"""The device physics of the paper: parameters, modes, electrostatics, statics, dynamics,
sensitivity, and their figures (Fig. 2, Fig. 3)."""
