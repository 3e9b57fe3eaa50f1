"""Writers of a layer set for the tools people print with; each reads the one layer model."""
