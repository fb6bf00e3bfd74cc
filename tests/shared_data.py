"""Where the project's shared test data lives: ../shared/data beside the repository (as on the
developers' machines and in CI), or the folder named by CLOUD2IFC_SHARED_DATA."""
import os
from pathlib import Path

SHARED_DATA = Path(os.environ.get("CLOUD2IFC_SHARED_DATA",
                                  Path(__file__).resolve().parents[2] / "shared" / "data"))
REAL_SCANS = SHARED_DATA / "real"
IFC_MODELS = SHARED_DATA / "ifc"
