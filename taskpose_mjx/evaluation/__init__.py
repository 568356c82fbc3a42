"""The seed paper's evaluation: synthetic trials, decision policies, the normality test, experiments."""
