"""Evolution experiments: bootstrap, generations, stages, the run store, resume, executors.

`ExperimentRun(mission_path, folder, seed=..., executor=...).run() -> summary dict` runs (or
resumes) one experiment; see `esm.experiment.runner` for the lifecycle, `store` for the run
folder and `executors` for where batches are flown."""

from esm.experiment.executors import Executor, LocalExecutor, make_executor
from esm.experiment.runner import ExperimentRun, derive_seed
from esm.experiment.store import RunStore

__all__ = ["Executor", "ExperimentRun", "LocalExecutor", "RunStore", "derive_seed", "make_executor"]
