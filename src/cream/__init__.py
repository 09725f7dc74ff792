"""cream: condensed real-time monocular depth by knowledge transfer."""

import os
from pathlib import Path

# cream reaches the network only when the user turns W&B online: OpenVINO/NNCF usage telemetry is opted out.
os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")


def _conf_dir() -> Path:
    """The checkout's conf/ (also behind an editable install), else the copy a wheel ships as cream/conf."""
    checkout = Path(__file__).resolve().parents[2] / "conf"
    return checkout if (checkout / "train.yaml").is_file() else Path(__file__).resolve().parent / "conf"


CONF_DIR = _conf_dir()  # the Hydra configs every command composes
