"""paad_data.model."""
