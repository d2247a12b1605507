"""What the arm *is*: CAD parameter schema, units, validation, importers, the MJCF builder."""
