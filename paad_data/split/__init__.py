"""paad_data.split."""
