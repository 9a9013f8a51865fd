"""Newton scene construction, stepping and the tactile kernel."""
