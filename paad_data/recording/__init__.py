"""paad_data.recording."""
