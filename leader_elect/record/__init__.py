"""Recordings: the MCAP writer and reader, bit-exact replay, and analysis of a run."""
