"""Studies: sets of scenes run together, with their summary tables and plots."""
