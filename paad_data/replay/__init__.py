"""paad_data.replay."""
