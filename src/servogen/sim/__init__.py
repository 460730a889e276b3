"""servogen.sim."""
