"""The simulated CTS: a model of the rig, its firmware logic, and an in-process link."""
