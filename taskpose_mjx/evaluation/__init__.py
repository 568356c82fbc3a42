"""The seed paper's evaluation: synthetic trials, the perception loop, decision policies, the
normality test, statistics, experiments."""
