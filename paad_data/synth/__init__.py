"""paad_data.synth."""
