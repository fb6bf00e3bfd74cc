"""cloud2ifc engine: point cloud -> slabs, storeys, walls, openings, spaces -> IFC4. Never imports Qt."""
__version__ = "0.1.0"

from pathlib import Path

#: resources/ (demo scan, default params, IDS); the project is installed editable (pip install -e .).
RESOURCES = Path(__file__).resolve().parent.parent / "resources"
