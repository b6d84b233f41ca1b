"""Test tools: node processes, a delaying TCP proxy."""
