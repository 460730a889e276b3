"""servogen.export."""
