"""Building -> IFC4 (ifcopenshell.api), IFC -> Building, and validation."""
from .write import write_ifc
from .read import read_ifc
from .validate import validate_ifc

__all__ = ["write_ifc", "read_ifc", "validate_ifc"]
