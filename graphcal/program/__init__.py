"""Measurement programs (thesis 4.2): ``options`` (plain data), ``spirals`` (targets on the
sphere), ``tracking`` (the IK that follows them target by target) and ``chains`` (many at once),
``follow`` (a whole program from its guide, vectorised), ``passes`` (passes and wrist flips), ``scatter``
(scattered poses toured) with ``moves`` and ``configurations``, ``docking`` (the moves between passes),
``collision`` (checked and re-planned in the cell), ``compensate``, ``rapid``, ``rapid_record``,
``recording`` and ``urscript`` (controller programs that record), ``program`` (:class:`Program`),
``stations`` (one program over a positioner's stations) and ``station_moves`` (the moves between them,
checked).
"""
