"""The simulation engine: the diffrax integration by sections, its events and holds, the tracked tension minimum, the result types, forward-mode tangents of the results."""
