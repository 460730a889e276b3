"""servogen.derive."""
