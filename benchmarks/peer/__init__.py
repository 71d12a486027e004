"""Physics comparisons with the peer code celadro (not speed benchmarks: those are in benchmarks/)."""
