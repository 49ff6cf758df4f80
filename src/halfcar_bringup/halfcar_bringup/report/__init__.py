"""What users look at: figures, report.html, the Foxglove layout and the live view."""
