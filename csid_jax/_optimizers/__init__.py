"""The optimizers: one family behind `AbstractOptimizer` (`_optimizer.py`), each a projected
method in a file of its own, their registry, the line search and stops they share, and
`minimize` with its checks and record. Nothing here simulates: an optimizer sees only a
`Problem` and its objective."""
