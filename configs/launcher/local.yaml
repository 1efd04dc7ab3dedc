# submitit's local executor: `workers` worker jobs as subprocesses of this machine, sharing the sweep's storage.
name: local
workers: 2
timeout_min: 600          # a job past this is killed; its trial is retried by the heartbeat rule
cpus_per_task: 1
folder: ${runs_dir}/submitit   # job logs and pickles, runs/submitit/<job id>/
