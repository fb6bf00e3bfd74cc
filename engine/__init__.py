"""cloud2ifc engine: point cloud -> slabs, storeys, walls, openings, spaces -> IFC4. Never imports Qt."""
__version__ = "0.1.0"

from importlib.resources import files
from pathlib import Path

#: The installed cloud2ifc.resources package (demo scan, default params, IDS). Wheels install
#: unzipped, so the package is a folder on disk and its files can be handed to readers by path.
RESOURCES = Path(str(files("cloud2ifc.resources")))
