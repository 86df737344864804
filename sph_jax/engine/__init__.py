"""The engine layer: the three kinds of object and the pure, differentiable step and rollouts.

``core`` (``Scene``, ``Params``, ``State``, ``Status``), ``ranges`` (valid ``Params`` ranges),
``neighbours`` (cell grid, Verlet list), ``rates`` (the force evaluation composed from
``physics`` as the scene says), ``step`` (integrators, time-step limits, status checks),
``rollouts`` (``simulate``, ``relax``), ``batch`` (``sweep`` over a batch of ``Params``),
``validation`` (input checks), ``capacity`` (buffer growth and fitting, host side).
"""
