"""The command-line layer (installed as ``paad_data.cli``): one module per command."""
