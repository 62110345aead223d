"""The thesis study: its constants and tables, case studies, batch runs, the demo's stages, the report."""
