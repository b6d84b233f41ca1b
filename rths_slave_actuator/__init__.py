"""Hydraulic-actuator sites: the emulated plant, the ideal site, the kind's constants."""
