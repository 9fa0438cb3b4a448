"""Geometry every stage shares: the local frame, segment predicates, corridors and
footprints (local ENU metres: x east, y north)."""
