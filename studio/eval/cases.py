"""The evaluation's vocabulary, defined once and light to import (the CLI parses with it before
any simulator loads): the cases of Table I, the lightings, the held-out seeds."""

from __future__ import annotations

from recorder.metadata import LIGHTINGS

__all__ = ["CASES", "DRIFT_M", "HELD_OUT_SEED", "LIGHTINGS", "PAPER_CASES", "PATIENCE", "SCENARIOS"]

CASES: dict[str, str] = {  # case -> scenario
    "hot_cold": "hot_cold",
    "hot_cold_seen": "hot_cold",  # a diagnostic: hot/cold in the training layouts
    "buried": "buried",
    "single_box": "mirror",
    "mirror": "mirror",
}
PAPER_CASES = ("hot_cold", "buried", "single_box", "mirror")  # Table I's rows
SCENARIOS = ("hot_cold", "buried", "mirror")
# A world seed fixes a scenario's layout and prompt whatever its variant (the heated distractor
# is added to the same bottles), so evaluation must not reuse a demonstration's seed. Collection
# counts from 0 (`safenight collect --seed`), evaluation from here on.
HELD_OUT_SEED = 1000
# The corrections' takeover rule (studio/eval/correction.py): the expert takes over once the
# policy's tool is more than DRIFT_M from the expert's path, or the rollout has run PATIENCE
# times the expert's plan without success.
DRIFT_M = 0.02
PATIENCE = 1.5
