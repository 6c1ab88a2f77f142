"""Dimensional synthesis: designs proposed by an NLP and judged by the guaranteed verifier."""
