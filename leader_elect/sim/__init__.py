"""Simulation: the vectorised array simulator (``arrays``), the members' own state machines
wired in memory (``members``), tuning, random graphs, settling reports and plots."""
