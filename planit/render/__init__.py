"""Off-screen pybullet videos of a PR2 moving among posed people and furniture."""
