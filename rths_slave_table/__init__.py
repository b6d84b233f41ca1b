"""Shaking-table + AMD sites: the emulated plant, the ideal site, the kind's constants."""
