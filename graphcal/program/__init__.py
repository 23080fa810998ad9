"""Measurement programs (thesis 4.2): ``options`` (plain data), ``spirals`` (targets on the
sphere), ``tracking`` (the IK that follows them), ``rapid`` (RAPID modules), ``program`` (:class:`Program`).
"""
