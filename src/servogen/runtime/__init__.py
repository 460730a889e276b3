"""servogen.runtime."""
