"""Planning affordances: the PlanIt model of where a robot should not go near people.

``features`` puts waypoints in each activity's local frame, ``densities`` holds
the von Mises, Beta and Gaussian log densities, ``params`` the 30 parameters and
the priors η (with JSON serialisation), ``model`` the mixture and the cost map,
``em`` the expectation-maximisation fit. Conventions: ``shared/PLANIT_MODEL.md``
and ``docs/learning.md``.
"""
