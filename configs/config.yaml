# osdbench root config. Compose with `osdbench config <overrides>`; groups select components by name.
defaults:
  - _self_
  - dataset: cmu
  - filter: kalmannet
  - dynamics: pd_inertia_bias
  - model: osdnet
  - trainer: default
  - observation: trace_like
  - profile: default
  - optional ablation: null
  - optional study: null
  - optional launcher: null   # local | slurm: sweep workers as submitit jobs (osdbench/jobs/launch.py)

# run name (runs/<name>/); derived from the components unless set
name: ${filter.name}-${dynamics.name}
seed: 0
seeds: [0]
eval_dataset: null       # evaluate on another dataset's test split (e.g. cmu) after training on `dataset`
eval_from_frame: 1       # metrics over frames 1..T-1 of each window (the authors'); 0 scores the given frame too
character:
  inertia: authors       # authors: their URDF (revolute links 1e-5 kg, diag(0.1) kg m^2) | shapes: box/cylinder/sphere
  frame: authors         # the body frame and Euler axes the loop's state is written in: authors: x left, y up, z
                         # forward, each joint Rz Rx Ry about those axes (their utils.py / URDF; the data and the
                         # outputs stay ours: converted at the loop's edge, osdbench/core/authors_frame.py) |
                         # ours: x right, y forward, z up (before issue 53)
  urdf: null             # null: the proxy (our segments' masses at half-bone, 69.89 kg) | PATH: the bodies of a URDF
                         # of the authors' structure, e.g. common/smpl_human.urdf of your own OSDCap clone (69.55 kg;
                         # never shipped: their repository has no licence); osdbench/simulators/character.py
device: cpu              # cpu | cuda | auto
# an observation outside these ranges is missing (flagged, held, no Kalman update): OnlineTracker and
# `osdbench refine` (osdbench/core/state.py, Plausibility)
plausibility:
  root_radius: 100.0     # m from the world origin
  max_angle: 12.57       # rad, any joint angle (two turns)
  quat_norm_min: 0.5     # the root quaternion's norm
  quat_norm_max: 1.5
compile: false           # torch.compile the closed-loop step (faster steps; ~1-2 min of compiling per process)
runs_dir: runs
reports_dir: reports
cache_dir: ${oc.env:OSDBENCH_CACHE,.cache/osdbench}
# sweeps and studies: Optuna RDB storage (SQLite file by default; a postgresql:// URL to share across machines)
storage: null
n_workers: auto          # worker processes for `osdbench sweep`: auto = one per usable core (1 torch thread each)
threads: auto            # torch threads of `osdbench run`: auto = 1 (the loop's per-frame ops gain nothing from more)
logger: csv              # csv | tensorboard | mlflow: where Lightning writes training metrics (runs/<name>/seed<k>/)
