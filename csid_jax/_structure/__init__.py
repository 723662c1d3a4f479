"""The appendage's structure: Euler-Bernoulli beam elements and modes (`_fea.py`), and the
3-D frame beam's bending, axial and torsion families (`_frame.py`)."""
