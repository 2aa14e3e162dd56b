"""Shared test set-up: a non-interactive matplotlib backend and quiet progress bars."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")
