"""servogen.robots."""
