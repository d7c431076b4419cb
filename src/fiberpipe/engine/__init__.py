"""The state and its evolution: Lees-Edwards box, neighbour search, rigid-fiber model, integrator, runner."""
