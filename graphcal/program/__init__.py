"""Measurement programs (thesis 4.2): ``options`` (plain data), ``spirals`` (targets on the
sphere), ``tracking`` (the IK that follows them target by target), ``follow`` (a whole program from
its guide, vectorised), ``rapid`` (RAPID modules), ``program`` (:class:`Program`).
"""
