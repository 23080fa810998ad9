"""Estimation: the factor graph and what a solve gives.

- ``options``: :class:`SolveOptions` (plain data; the command line reads its defaults);
- ``noise``: per-pose noise models from the joint noise;
- ``setup``: the :class:`Setup` record (layout, fixed set and why, priors, noise model) and how it is
  settled; ``free_set``: a URDF chain's fixed set chosen from the data;
- ``graph``: the set-up stage (``decide_setup``) and ``build_problem``; ``problem``: the factor graph built
  from a set-up, its keys and the numpy mirror of its Jacobian; ``newton``: the Gauss-Newton step of its rows;
- ``consistent``: a dataset moved onto its constraints, where structural identifiability is judged;
- ``outliers``: poses the noise model does not explain; ``seating``: the socket seating error;
  ``far``: parameters moved beyond any plausible error, and the likely cause;
- ``layout``: the names of the estimated quantities and their columns; ``chain``: a batch's kinematics at its
  current parameters; ``priors``: weak priors toward nominal and what the data determined against them;
- ``gravity_load``: the gravity torques that load the joints when no torque columns are recorded;
- ``positioner``: fixture centres that move with an external positioner's joints;
- ``rank``: the rank check of a solve; ``identifiability``: the full analysis (thesis 3.5);
- ``solve``: the pipeline of stages, GTSAM Levenberg-Marquardt and marginals; ``lm``: LM driven one iteration
  at a time; ``result``: :class:`CalibrationResult`; ``diagnostics``: its :class:`Status` and what the
  solve found on its way;
- ``result_json`` with ``result_schema``: the result's file form, written and read back; ``evaluate``: a result
  read from a file evaluated on its dataset, no solve;
- ``generalisation``: will the calibration generalise beyond its poses (a verdict with reasons);
- ``heldout``: the predicted held-out error (noise part plus the covariance at held-out-like poses);
- ``fit_report``: the lmfit-style text and Markdown report; ``report_sections``: the sections made of the result;
- ``live``: the estimate while the robot is still recording (an update evaluates its new poses, every pose only
  when the estimate has moved or the poses have grown enough);
- ``scale``: the thesis's two-rod interpolation (3.4); ``resolve``: re-solving a result JSON.
"""
