"""What an optimizer solves: `AbstractObjective` (the protocol of J(z) of the scaled
design), `ConstraintSet` (the paper's four sets) and `Problem`, which joins them."""
