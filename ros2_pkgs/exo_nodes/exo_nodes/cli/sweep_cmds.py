"""Commands of this area register on exo_nodes.cli.app (filled in by its owner)."""
