"""The papers' closed loops and their scenarios (above ``control``)."""
