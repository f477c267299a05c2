"""Presentation: figures, HTML reports, the batch and monitoring pages."""
