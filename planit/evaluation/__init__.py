"""Evaluating trajectory costs against crowd judgements (PLANIT_MODEL.md, "Metrics", "Baselines").

``metrics`` ranks an environment's trajectories by cost and scores the ranking,
``scores`` turns labels into ground-truth trajectory scores, ``baselines`` holds
the paper's comparison costs, ``learned`` the learned model's trajectory costs.
"""
