"""Forcing: file readers, in-memory inputs and analytic fields."""
