"""The state and its evolution: Lees-Edwards box, neighbour search, rigid-fibre model, integrator, runner."""
