"""Simulation: ``shadow`` (the shadow robot on the ball-bar and the one recorder every simulator uses),
``program_run`` (the shadow robot runs a program), ``verification`` (a simulated tracker measurement),
``dynamics`` (simulated clamping and friction files); ``options`` holds the defaults,
``defaults`` the illustrative values the simulations use; ``reach`` (configurations with the ball on
the sphere or in a socket), ``encoders`` (quantisation, the direction of approach), ``positioner`` and
``station_run`` (a gimbal an external positioner carries, one program per station).
"""
