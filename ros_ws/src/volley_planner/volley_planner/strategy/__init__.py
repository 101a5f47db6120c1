"""The hit-state strategy: where and how to hit a predicted puck (eqs. 40-41)."""
