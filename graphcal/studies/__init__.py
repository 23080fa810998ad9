"""Studies built on many solves: ``identifiability`` (of a dataset, Table 3.1), ``sensitivity``
(Tables 3.2-3.8), ``dynamics_comparison`` (Tables 5.2 vs 5.3), ``crossval`` (by fixture group), ``table42``;
and planning: ``planning`` (a program's prediction), ``pose_choice`` (its recorded targets), ``pose_bound``
(the reachable-pose bound and scattered choices), ``linearised`` (identifiability at a given model, no solve),
``spiral_plan`` (the spiral program), ``positioner_plan`` (what station programs identify), ``program_plan`` (the
default program), ``setup_search`` with ``setup_goals`` and ``setup_candidates`` (the set-up search, what it aims
for, each candidate planned).
"""
