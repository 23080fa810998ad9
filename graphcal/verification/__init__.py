"""Verification against an external measurement system (thesis 5.5): ``data`` (the verification
CSV, the models to compare), ``frames`` (best-fit base and tool frames), ``accuracy`` (errors, ISO 9283),
``verify`` (:class:`Verification`), ``base_frame`` (the base frame from joints 1 and 2: a joint fit or circles,
the TCP frame from three markers), ``constancy`` (the ball-bar's checks, 5.4: a constant rod, a still
fixed point).
"""
