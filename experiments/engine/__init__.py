"""The task engine: runs of an optimization (`tasks`: `Run`, `RunResult`, `Store`,
evaluations), their execution on a Dask cluster or in process (`cluster`), the results
folder's atomic files and locks (`results`), and the argparse types every command shares
(`arguments`). It knows no paper case: the sweep and the studies build their runs on it."""
