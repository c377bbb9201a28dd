"""qorl.realtime: quasi-online operation against a robot in another process.

* :mod:`qorl.realtime.protocol` -- the versioned wire protocol (``docs/protocol.md``);
* :mod:`qorl.realtime.robot` -- the asynchronous ``Robot`` interface, ``SimulatedRobot``;
* :mod:`qorl.realtime.zmq_robot` -- ``RemoteRobot``, the ZeroMQ client;
* :mod:`qorl.realtime.sim_server` -- ``SimServer`` behind ``qorl robot serve-sim``;
* :mod:`qorl.realtime.experience_log` -- the durable SQLite ``ExperienceLog``;
* :mod:`qorl.realtime.learner` -- ``RealTimeLearner``, the loop behind ``qorl learn``.

Nothing is imported here, so ``import qorl`` stays free of ZeroMQ and SQLite.
"""
