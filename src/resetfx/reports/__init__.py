"""reports: everything a person reads (documents as Markdown and HTML, figures, CSV and JSON),
written through resetfx.reports.outputs.OutputDir."""
