"""Exports of recorded episodes to the formats people train with.

FORMATS names them (light to import: the CLI builds its parser from it); the exporters are in
recorder/export/formats.py.
"""

from typing import Final

FORMATS: Final[dict[str, str]] = {
    "lerobot": "LeRobot v2.1 + GR00T modality.json (LeRobot 0.3, GR00T N1.5)",
    "lerobot-v3": "LeRobot v3.0 (LeRobot 0.4 and later)",
}
