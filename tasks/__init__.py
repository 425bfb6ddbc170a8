"""Stage logic of bridgenav as plain, typed functions; Prefect wrappers live in each stage's task module."""
