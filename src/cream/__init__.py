"""cream: condensed real-time monocular depth by knowledge transfer."""

import os

# cream reaches the network only when the user turns W&B online: OpenVINO/NNCF usage telemetry is opted out.
os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")
