"""Choosing what the crowd labels next: how much a trajectory's label would teach the model."""
