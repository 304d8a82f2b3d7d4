"""The plant and nothing else: the airframe (Table I), the MJCF model, the rotor plugin that
runs the motor lag, thrust, drag and gyroscopic torque inside ``mj_step``, the Action2RPM mixer,
the C kernels, and the simulators that step them.

* :mod:`quad_mj.sim.airframe`: :class:`~quad_mj.sim.airframe.Airframe`, the frozen parameters
  and the allocation matrix (27);
* :mod:`quad_mj.sim.model`: the MJCF model built from an airframe, and the control period;
* :mod:`quad_mj.sim.mixer`: Action2RPM (25)-(29);
* :mod:`quad_mj.sim.physics`: :class:`~quad_mj.sim.physics.Simulator`,
  :class:`~quad_mj.sim.physics.BatchSimulator`, state readers;
* :mod:`quad_mj.sim.rotor` (C plugin) and :mod:`quad_mj.sim.kernels` (C hot path).

Nothing here knows of tasks, rewards or learning: the layers above import this one, never the
other way round.
"""
