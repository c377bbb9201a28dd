"""qorl.realtime: quasi-online operation against a robot in another process.

* :mod:`qorl.realtime.protocol` -- the versioned wire protocol (``docs/protocol.md``);
* :mod:`qorl.realtime.robot` -- the asynchronous ``Robot`` interface (the client contract);
* :mod:`qorl.realtime.simulated_robot` -- ``SimulatedRobot``, an env as an in-process robot;
* :mod:`qorl.realtime.zmq_robot` -- ``RemoteRobot``, the ZeroMQ client;
* :mod:`qorl.realtime.robot_server` -- ``EnvRobot`` and ``RobotServer``, the robot's side
  (``qorl robot serve-sim``, ``examples/robot_template.py``);
* :mod:`qorl.realtime.transport` -- the link's sockets: CURVE keys, open loopback addresses;
* :mod:`qorl.realtime.experience_log` -- the durable SQLite ``ExperienceLog``;
* :mod:`qorl.realtime.learner` -- ``RealTimeLearner``, the loop behind ``qorl learn``.

Nothing is imported here, so ``import qorl`` stays free of ZeroMQ and SQLite.
"""
