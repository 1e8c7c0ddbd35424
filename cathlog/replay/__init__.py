"""Replay: re-run recorded episodes, and perception and the correction loop on recorded data."""
