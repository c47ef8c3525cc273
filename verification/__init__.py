"""Verification harness: reference solutions, convergence studies, cross-code comparison."""
