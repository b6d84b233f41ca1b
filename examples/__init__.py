"""The example configs, installed as the package data ``rths.examples`` (``rths.example``)."""
