"""paad_data.viz."""
