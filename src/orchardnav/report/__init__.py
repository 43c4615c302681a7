"""Tables (rich) and plots (matplotlib, Agg) of results."""
