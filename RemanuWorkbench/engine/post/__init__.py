"""Post-processors: one module per controller language, each turning a RobotProgram into the
controller's files. ``krl`` writes KUKA KRL (.src/.dat) and ``krl_check`` parses and validates
KRL (the ``remanu krl check`` command and the tests of the writer)."""
