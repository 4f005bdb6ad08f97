"""The swarm's pure logic: the controller and its parts, shared by the brain and the simulator."""
