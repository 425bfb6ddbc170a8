"""Thin Prefect flows wiring bridgenav's stage tasks, and the ``bridgenav`` command line."""
