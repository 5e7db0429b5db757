"""What a user runs: one run, a sweep, the comparison with the monolithic model, the stable-step search and
the paper's report."""
