"""Single source of truth for every table bridgenav writes and the SQL analysts run on them."""

from schemas.tables import TABLES, TableSpec, get_spec, validate

__all__ = ["TABLES", "TableSpec", "get_spec", "validate"]
