"""Trial statistics, aggregates with confidence intervals, paired comparisons."""
