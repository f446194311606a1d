"""Output: the variables and writers of fields, tracks and point series, restart files, and what a run gives back."""
