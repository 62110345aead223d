"""Errors raised for bad case data: every message names file, table/field and row."""

__all__ = ["CaseDataError"]


class CaseDataError(ValueError):
    """Case data that is missing, malformed or outside its valid range."""
