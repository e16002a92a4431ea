"""For people: figures, the wiring, and Meshcat (a localhost server, recordings, the
estimate's ghost)."""
