"""paad_data.align."""
