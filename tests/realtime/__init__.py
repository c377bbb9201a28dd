"""Tests of qorl.realtime: protocol, robots, experience log, real-time loop, processes."""
