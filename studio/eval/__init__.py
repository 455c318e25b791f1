"""Closed-loop policy evaluation: rollouts, the paper's Table I protocol, attention analysis."""
