"""Stage logic as plain, typed functions; each stage's task module wraps it for Prefect."""
