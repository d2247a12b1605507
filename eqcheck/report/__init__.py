"""The documents: terminal tables, Markdown reports, drift and headroom plots, rendered poses."""
