"""Pure numerics shared by the nodes: no network, clock or disk in here."""
