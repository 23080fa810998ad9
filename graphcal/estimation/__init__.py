"""Estimation: the factor graph and what a solve gives.

- ``options``: :class:`SolveOptions` (plain data; the command line reads its defaults);
- ``noise``: per-pose noise models from the joint noise;
- ``graph``: the factor graph, its keys and the numpy mirror of its Jacobian;
- ``rank``: the rank check of a solve; ``identifiability``: the full analysis (thesis 3.5);
- ``solve``: GTSAM Levenberg-Marquardt and marginals; ``result``: :class:`CalibrationResult`;
- ``fit_report``: the lmfit-style text and Markdown report;
- ``scale``: the thesis's two-rod interpolation (3.4); ``resolve``: re-solving a result JSON.
"""
