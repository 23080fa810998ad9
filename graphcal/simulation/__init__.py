"""Simulation: ``shadow`` (the shadow robot on the ball-bar and the one recorder every simulator uses),
``program_run`` (the shadow robot runs a program), ``verification`` (a simulated tracker measurement),
``dynamics`` (simulated clamping and friction files); ``options`` holds the defaults,
``defaults`` the illustrative values the simulations use.
"""
