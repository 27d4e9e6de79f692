"""Running members: child processes (``processes``), the cluster launcher (``cluster``), local
members for tests and benchmarks (``local``), port choice, and the safety ledger."""
