"""radswarm services: one asyncio process per service, thin wiring of the mesh to pure logic."""
