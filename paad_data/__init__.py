"""paad-data: robot recordings to PAAD failure-prediction training data.

Importing this package stays light: torch is imported only by ``paad_data.model``.
"""

__version__ = "0.1.0"

from paad_data.errors import PaadError

__all__ = ["PaadError", "__version__"]
