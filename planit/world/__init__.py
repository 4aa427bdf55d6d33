"""Rooms: the environment spec, its vocabulary and geometry, a generator, descriptions, drawings."""
