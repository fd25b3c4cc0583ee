"""Controllers: the paper's nested PID genome (18 gains) and its initialisation bounds."""
