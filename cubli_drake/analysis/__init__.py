"""Analyses of the plant and of a scenario's loop: linearization summaries, the closed
loop's stability and margins, the region of attraction, system identification."""
