"""Launchers: one sweep spread over many processes or machines by an existing distributed engine."""
