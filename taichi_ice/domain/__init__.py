"""Domains: the geography of a case's grid (lonlat, the Arctic)."""
