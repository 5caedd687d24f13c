"""A PRISM campaign: modules with one job each, imported directly (nothing is re-exported here).

- ``keys``      how trajectories and label requests are named (``TrajectoryKey``, ``LabelKey``);
- ``config``    ``CampaignConfig``, its bounds and defaults (``scenario_config``);
- ``actions``   what the planner asks for (``NeedTrajectories``, ``NeedLabels``, ``Train``, ``Done``);
- ``store``     the ``CampaignStore`` protocol a runner provides, and ``MemoryStore``;
- ``planner``   ``CampaignPlanner``, the "what comes next" state machine;
- ``results``   ``IterationResult``, one iteration's row;
- ``run``       carrying the actions out (``drive``, ``execute_train``);
- ``baselines``, ``labelcache``  uniform baselines and the experiments' label cache.
"""
