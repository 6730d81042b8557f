"""The thesis's lab test sequences."""
