"""Robot trajectories: the PR2 footprint, collision checks, OMPL planning, diverse sampling."""
