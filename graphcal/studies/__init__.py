"""Studies built on many solves: ``identifiability`` (of a dataset, Table 3.1), ``sensitivity``
(Tables 3.2-3.8), ``dynamics_comparison`` (Tables 5.2 vs 5.3), ``crossval`` (by fixture group), ``table42``.
"""
