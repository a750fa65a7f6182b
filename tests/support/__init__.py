"""Code the tests and the benchmarks share: servers in subprocesses, campaigns, generators."""
