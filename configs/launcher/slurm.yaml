# A submitit job array on SLURM: `workers` array tasks, each one single-threaded sweep worker. The storage must
# be reachable from every node: storage=postgresql://... (SQLite only on a shared filesystem, with a warning).
name: slurm
partition: null           # launcher.partition=gpu ...; null = the cluster's default
workers: 8                # array size
array_parallelism: null   # at most this many tasks at once (null = all)
timeout_min: 240
cpus_per_task: 1
mem_gb: 8
folder: ${runs_dir}/submitit
additional_parameters: {}  # passed to sbatch, e.g. {account: myproject, qos: normal}
