"""servogen.control — the controller at run time, from generated models.

``state`` (explicit state, configuration), ``law`` (observer, controller and adaptive law
of one sample as one CasADi graph), ``controller`` (evaluates it, interpreted or
compiled), ``gains`` and ``bounds`` (validated parameters), ``trajectories`` (desired
images). Never imports SymPy, ``servogen.derive`` or ``servogen.sim``.
"""
