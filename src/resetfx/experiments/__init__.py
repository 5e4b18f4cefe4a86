"""experiments: the studies (closed-loop sweeps, step responses, float vs fixed, the paper's tables
and claims, the orderings); each returns a frozen result and writes nothing (files: resetfx.reports)."""
