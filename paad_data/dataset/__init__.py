"""paad_data.dataset."""
