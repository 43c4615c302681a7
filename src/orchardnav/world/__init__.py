"""The simulated truth: terrain and slip processes, actuators, the world state."""
