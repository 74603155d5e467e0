"""Environments of the CCE paper, registered on import."""
