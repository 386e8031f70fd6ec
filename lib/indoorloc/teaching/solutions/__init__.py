"""Reference solutions of the implementation exercises (kept apart from the stubs)."""
