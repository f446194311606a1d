"""Drivers: a simulation, ensembles, the command line."""
